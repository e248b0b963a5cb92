//! What the scheduler and the memory system did to one thread during one piece of work:
//! preemptions, page faults, a change of CPU. Read with `getrusage(RUSAGE_THREAD)` and
//! `sched_getcpu` (two system calls, no allocation) around each graph run and each
//! `Engine::process`, so the latency bench can say where a slow frame's time went (design §8).

/// Counters of one thread over one piece of work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ThreadCounters {
    /// The thread was preempted (descheduled while runnable) this many times.
    pub involuntary_switches: u32,
    /// The thread blocked (waited) this many times.
    pub voluntary_switches: u32,
    /// Page faults served without I/O (first touch of memory, copy-on-write).
    pub minor_faults: u32,
    /// Page faults that needed I/O.
    pub major_faults: u32,
    /// The thread ended on another CPU than it started on.
    pub migrated: bool,
}

/// The counters at one instant, for [`Snapshot::since`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Snapshot {
    nivcsw: i64,
    nvcsw: i64,
    minflt: i64,
    majflt: i64,
    cpu: i32,
}

impl Snapshot {
    /// This thread's counters now (zeros where the OS does not tell).
    pub fn now() -> Self {
        // SAFETY: a zeroed rusage is a valid out-parameter; RUSAGE_THREAD reads the caller's.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: valid pointer to local storage.
        let ok = unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) } == 0;
        // SAFETY: no arguments; returns -1 where unsupported.
        let cpu = unsafe { libc::sched_getcpu() };
        if !ok {
            return Self { nivcsw: 0, nvcsw: 0, minflt: 0, majflt: 0, cpu };
        }
        Self { nivcsw: usage.ru_nivcsw, nvcsw: usage.ru_nvcsw, minflt: usage.ru_minflt, majflt: usage.ru_majflt, cpu }
    }

    /// What changed on this thread since `self`.
    pub fn since(&self) -> ThreadCounters {
        let now = Self::now();
        let delta = |a: i64, b: i64| u32::try_from(b.saturating_sub(a)).unwrap_or(u32::MAX);
        ThreadCounters {
            involuntary_switches: delta(self.nivcsw, now.nivcsw),
            voluntary_switches: delta(self.nvcsw, now.nvcsw),
            minor_faults: delta(self.minflt, now.minflt),
            major_faults: delta(self.majflt, now.majflt),
            migrated: self.cpu >= 0 && now.cpu >= 0 && self.cpu != now.cpu,
        }
    }
}

/// The three threads of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameThreads {
    /// The thread that called `Engine::process` (preprocessing, the pose refinement, waiting,
    /// postprocessing).
    pub caller: ThreadCounters,
    /// The depth worker, over its graph run.
    pub depth: ThreadCounters,
    /// The pose worker, over its graph run (zeros without a previous frame).
    pub pose: ThreadCounters,
}
