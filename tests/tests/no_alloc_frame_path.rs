//! Our own frame-path code allocates nothing: preprocessing, resampling, pose math and
//! TUM-line formatting run thousands of times under a counting global allocator.
//! (tract's allocations inside the graph runs are measured by `benches`' `alloc_census`;
//! the fixed-memory work removes them.) One test per binary: the counter is global.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use dfinenet_runtime::pose::{isometry_from_vec6, write_tum_line, Trajectory};
use dfinenet_runtime::preprocess::{resample_plane, rgb_to_normalised_chw, sparse_depth_to_input};
use dfinenet_tests::SyntheticFrame;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
thread_local!(static ARMED: Cell<bool> = const { Cell::new(false) });

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn preprocessing_and_pose_math_allocate_nothing() {
    let frame = SyntheticFrame::new(640, 480, 3);
    let f = frame.frame(1);
    let (w, h) = (80, 60);
    let mut rgb = vec![0.0f32; 3 * w * h];
    let mut sparse = vec![0.0f32; w * h];
    let mut sensor = vec![0.0f32; 640 * 480];
    let mut trajectory = Trajectory::default();
    let mut line = heapless::String::<160>::new();

    ARMED.with(|a| a.set(true));
    for k in 0..2_000 {
        rgb_to_normalised_chw(&f.rgb, w, h, &mut rgb);
        sparse_depth_to_input(&f.depth, w, h, 1.0 / 15.0, &mut sparse);
        if k % 100 == 0 {
            resample_plane(&sparse, w, h, &mut sensor, 640, 480);
        }
        let rel = isometry_from_vec6(&[0.01, 0.0, 0.02, 0.001, 0.002, 0.003]);
        let world = trajectory.push(&rel);
        line.clear();
        write_tum_line(&mut line, f64::from(k) / 30.0, &world).unwrap();
    }
    ARMED.with(|a| a.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0, "the frame path allocated");
    assert!(sparse.iter().any(|&d| d > 0.0) && !line.is_empty());
}
