//! Size classes of the fixed pool: four per power of two (at most 25 % rounding waste),
//! each block aligned to the largest power of two not above its size (capped at a page),
//! so a block of a class serves every request that maps to that class, alignment included.

/// Largest alignment the pool serves; larger ones are refused (and reported as overflow).
pub(crate) const MAX_ALIGN: usize = 4096;

/// Smallest block: holds the free list's next pointer and satisfies `max_align_t`.
const MIN_BLOCK: usize = 16;

/// Classes up to 2^47 bytes: more than any arena this pool will reserve.
pub(crate) const CLASSES: usize = 1 + 4 * (47 - 4);

/// The class index for a request of `size` bytes aligned to `align`, or `None` when the
/// pool cannot serve it (alignment above a page, or absurd size).
pub(crate) fn class_of(size: usize, align: usize) -> Option<usize> {
    if align > MAX_ALIGN {
        return None;
    }
    let s = size.max(align).max(MIN_BLOCK);
    if s == MIN_BLOCK {
        return Some(0);
    }
    // s in (2^p, 2^(p+1)]: n = s-1 in [2^p, 2^(p+1)); the two bits below the top one pick
    // one of the four steps of 2^(p-2).
    let n = s - 1;
    let p = (usize::BITS - 1 - n.leading_zeros()) as usize;
    let sub = (n >> (p - 2)) & 3;
    let class = 1 + (p - 4) * 4 + sub;
    (class < CLASSES).then_some(class)
}

/// Block size of `class`, bytes.
pub(crate) fn block_size(class: usize) -> usize {
    if class == 0 {
        return MIN_BLOCK;
    }
    let p = (class - 1) / 4 + 4;
    let sub = (class - 1) % 4;
    (1usize << p) + ((sub + 1) << (p - 2))
}

/// Alignment of every block of `class`.
pub(crate) fn block_align(class: usize) -> usize {
    let size = block_size(class);
    (1usize << (usize::BITS - 1 - size.leading_zeros())).min(MAX_ALIGN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_request_fits_its_class_with_bounded_waste() {
        let sizes = (1..5000).chain([4095, 4096, 4097, 65_536, 1 << 20, (1 << 20) + 1, 3 * (1 << 22) + 7]);
        for size in sizes {
            for align in [1, 8, 16, 64, 128, 4096] {
                let class = class_of(size, align).unwrap();
                let block = block_size(class);
                let need = size.max(align).max(16);
                assert!(block >= need, "size {size} align {align}: block {block}");
                assert!(block_align(class) >= align, "size {size} align {align}");
                if need > 16 {
                    assert!(block * 4 <= need * 5 + 3 * 4, "size {size}: block {block} wastes > 25 %");
                }
                if class > 0 {
                    assert!(block_size(class - 1) < need, "size {size}: a smaller class would do");
                }
            }
        }
    }

    #[test]
    fn classes_are_increasing_and_unservable_requests_are_refused() {
        for c in 1..CLASSES {
            assert!(block_size(c) > block_size(c - 1));
        }
        assert_eq!(class_of(8, 8192), None);
        assert_eq!(class_of(usize::MAX / 2, 8), None);
        assert_eq!(block_size(class_of(20, 1).unwrap()), 20);
        assert_eq!(block_size(class_of(33, 1).unwrap()), 40);
    }
}
