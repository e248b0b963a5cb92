#!/usr/bin/env python3
"""Writes the committed seed corpus of the fuzz targets (fuzz/corpus/<target>/).

The seeds are a handful of well-formed inputs per target, each in the byte format its decoder
documents (fuzz/src/lib.rs for frame_engine and ffi_process, the comment at the top of
fuzz_targets/shm_frame.rs, and for model_contract one selector byte followed by a fixture
graph). libFuzzer mutates from there, so every target starts from frames the engine accepts
and from headers the service reads, instead of spending its first hours finding them.

    python3 fuzz/make_corpus.py
"""

import math
import pathlib
import struct

FUZZ = pathlib.Path(__file__).resolve().parent
FIXTURES = FUZZ.parent / "tests" / "fixtures" / "models"

# fuzz/src/lib.rs, mod flags
CONSISTENT = 1 << 0
F32_DEPTH = 1 << 1
LIE_RGB_STRIDE = 1 << 2
LIE_DEPTH_STRIDE = 1 << 3
LIE_RGB_LEN = 1 << 4
LIE_DEPTH_LEN = 1 << 5
LIE_SIZE = 1 << 6
LIE_INTRINSICS = 1 << 7
SENSOR_OUT = 1 << 8
SENSOR_OUT_WRONG = 1 << 9
MODEL_OUT_WRONG = 1 << 10
RAW_TIMESTAMPS = 1 << 11
NULL_RGB = 1 << 12
NULL_DEPTH = 1 << 13
NULL_ARG = 1 << 14
ODD_DEPTH = 1 << 15

# u16 depth samples are read high byte first from the pool (lib.rs): 1.0–4.8 m at 5000 per
# metre, with gaps (0 = missing), between RGB-ish bytes.
U16_POOL = bytes([0x13, 0x88, 0x00, 0x00, 0x30, 0xD4, 0x5D, 0xC0, 0x00, 0x00, 0x27, 0x10, 0x40, 0x00, 0x2E, 0xE0])
# f32 metres, with the values design §9 says are treated as missing.
F32_POOL = struct.pack("<8f", 2.0, 0.0, float("nan"), -1.0, 3.5, math.inf, 1.25, 4.0)


def frame_spec(flags, frames, w, h, *, scale=5000.0, shape=(64, 64, 128, 128), rgb_stride=None,
               depth_stride=None, rgb_len=None, depth_len=None, size=None, intrinsics=None,
               timestamps=None, start=1 << 38, step=33_333, null_arg=0, depth_format=0, pool=U16_POOL):
    """FrameSpec bytes (fuzz/src/lib.rs): w and h are the pixel sizes (1..=64)."""
    b = struct.pack("<HBBBf4B", flags, frames - 1, w - 1, h - 1, scale, *shape)
    if flags & LIE_RGB_STRIDE:
        b += struct.pack("<Q", rgb_stride)
    if flags & LIE_DEPTH_STRIDE:
        b += struct.pack("<Q", depth_stride)
    if flags & LIE_RGB_LEN:
        b += struct.pack("<H", rgb_len)
    if flags & LIE_DEPTH_LEN:
        b += struct.pack("<H", depth_len)
    if flags & LIE_SIZE:
        b += struct.pack("<II", *size)
    if flags & LIE_INTRINSICS:
        b += struct.pack("<4d", *intrinsics)
    if flags & RAW_TIMESTAMPS:
        b += struct.pack(f"<{frames}Q", *timestamps)
    else:
        b += struct.pack("<Q", start) + struct.pack(f"<{frames}I", *([step] * frames))
    b += struct.pack("<BI", null_arg, depth_format)
    return b + pool


FRAME_SEEDS = {
    "u16_16x12_two_frames": frame_spec(CONSISTENT, 2, 16, 12),
    "f32_64x48_three_frames": frame_spec(CONSISTENT | F32_DEPTH, 3, 64, 48, pool=F32_POOL),
    "u16_8x6_sensor_out": frame_spec(CONSISTENT | SENSOR_OUT, 2, 8, 6),
    "u16_sensor_out_short": frame_spec(CONSISTENT | SENSOR_OUT | SENSOR_OUT_WRONG, 1, 8, 6),
    "u16_model_out_short": frame_spec(CONSISTENT | MODEL_OUT_WRONG, 1, 8, 6),
    "rgb_stride_near_max": frame_spec(CONSISTENT | LIE_RGB_STRIDE, 1, 16, 12, rgb_stride=(1 << 64) - 3),
    "depth_stride_padded": frame_spec(CONSISTENT | LIE_DEPTH_STRIDE, 1, 16, 12, depth_stride=17),
    "rgb_short": frame_spec(CONSISTENT | LIE_RGB_LEN, 1, 16, 12, rgb_len=16 * 12 * 3 - 1),
    "depth_short": frame_spec(CONSISTENT | LIE_DEPTH_LEN, 1, 16, 12, depth_len=16 * 11),
    "size_16384x1": frame_spec(CONSISTENT | LIE_SIZE, 1, 16, 12, size=(16384, 1)),
    "intrinsics_nan": frame_spec(CONSISTENT | LIE_INTRINSICS, 1, 16, 12,
                                 intrinsics=(float("nan"), 10.0, 8.0, 6.0)),
    "timestamps_back": frame_spec(CONSISTENT | RAW_TIMESTAMPS, 3, 16, 12,
                                  timestamps=(2_000_000, 1_000_000, 2_000_000)),
    "scale_zero": frame_spec(CONSISTENT, 1, 16, 12, scale=0.0),
    "no_valid_depth": frame_spec(CONSISTENT, 1, 16, 12, pool=b"\x00"),
    "c_null_rgb": frame_spec(CONSISTENT | NULL_RGB, 1, 16, 12),
    "c_null_frame": frame_spec(CONSISTENT | NULL_ARG, 1, 16, 12, null_arg=0),
    "c_odd_depth": frame_spec(CONSISTENT | ODD_DEPTH, 1, 16, 12, depth_format=1),
    "c_unknown_format": frame_spec(CONSISTENT | ODD_DEPTH, 1, 16, 12, depth_format=7),
}


def align(n, a):
    return (n + a - 1) // a * a


def shm_header(*, version=2, rgb_format=1, timestamp=1_000_000, w=0, h=0, rgb_offset=0, rgb_stride=0,
               depth_offset=0, depth_stride=0, depth_format=0, scale=0.0, fx=0.0, fy=0.0, cx=0.0, cy=0.0,
               payload_len=0):
    """dfn_shm_frame_header's fields in declaration order; version 2 is DFN_SHM_PROTOCOL_VERSION."""
    return struct.pack("<IIQQQQIIQQQQIf4dQ", version, rgb_format, 7, 1, timestamp, 0, w, h, rgb_offset,
                       rgb_stride, depth_offset, depth_stride, depth_format, scale, fx, fy, cx, cy, payload_len)


def packed_layout(w, h, sample_bytes):
    """FrameLayout::packed: RGB rows first, depth at a 64-byte-aligned offset."""
    depth_offset = align(3 * w * h, 64)
    return depth_offset, depth_offset + sample_bytes * w * h


def shm_raw_seed(w, h, depth_format, sample_bytes, pool):
    depth_offset, payload = packed_layout(w, h, sample_bytes)
    header = shm_header(w=w, h=h, rgb_stride=3 * w, depth_offset=depth_offset, depth_stride=w,
                        depth_format=depth_format, scale=5000.0, fx=float(w), fy=float(w), cx=w / 2, cy=h / 2,
                        payload_len=payload)
    return bytes([0]) + header + struct.pack("<HHH", 64, 64, payload) + pool


SHM_SEEDS = {
    "well_formed_u16_16x12": bytes([1, 15, 11]) + shm_header() + U16_POOL,
    "well_formed_f32_64x48": bytes([3, 63, 47]) + shm_header() + F32_POOL,
    "offsets_raw_misaligned": bytes([1 | 4, 15, 11]) + shm_header(rgb_offset=0, depth_offset=577) + U16_POOL,
    "strides_raw_zero": bytes([1 | 8, 15, 11]) + shm_header() + U16_POOL,
    "payload_len_huge": bytes([1 | 16, 15, 11]) + shm_header(payload_len=(1 << 64) - 1) + U16_POOL,
    "size_over_limits": bytes([1 | 32, 15, 11]) + shm_header(w=65, h=12) + U16_POOL,
    "version_99": bytes([1 | 64, 15, 11]) + shm_header(version=99, depth_format=1) + U16_POOL,
    "intrinsics_raw_zero": bytes([1 | 128, 15, 11]) + shm_header() + U16_POOL,
    "raw_u16_4x2": shm_raw_seed(4, 2, 1, 2, U16_POOL),
    "raw_f32_8x6": shm_raw_seed(8, 6, 2, 4, F32_POOL),
}

MODEL_SEEDS = {f"depth_{p.stem}": b"\x00" + p.read_bytes()
               for p in sorted(FIXTURES.glob("*.onnx")) if "pose" not in p.stem}
MODEL_SEEDS.update({f"pose_{p.stem}": b"\x01" + p.read_bytes()
                    for p in sorted(FIXTURES.glob("*.onnx")) if "pose" in p.stem})


def write(target, seeds):
    folder = FUZZ / "corpus" / target
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.iterdir():
        old.unlink()
    for name, data in seeds.items():
        (folder / name).write_bytes(data)
    print(f"{folder.relative_to(FUZZ.parent)}: {len(seeds)} seeds, {sum(map(len, seeds.values()))} bytes")


if __name__ == "__main__":
    write("frame_engine", FRAME_SEEDS)
    write("ffi_process", FRAME_SEEDS)
    write("shm_frame", SHM_SEEDS)
    write("model_contract", MODEL_SEEDS)
