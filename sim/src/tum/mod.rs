//! The TUM RGB-D folder layout, read and written by the same code for real sequences (TUM,
//! or a user's own sensor laid out the same way) and for simulated ones.
//!
//! ```text
//! rgb/<t>.png          8-bit RGB                 rgb.txt          "t rgb/<t>.png"
//! depth/<t>.png        16-bit, depth_factor/m    depth.txt        "t depth/<t>.png"
//! groundtruth.txt      "t tx ty tz qx qy qz qw"  (T_world←cam, quaternion w last)
//! associations.txt     "t rgb/<t>.png t depth/<t>.png"   (optional for real data)
//! calibration.txt      width, height, fx, fy, cx, cy, depth_factor (ours; optional)
//! sparse_<sensor>/<t>.png   simulated sensor input, same encoding as depth/
//! ```

mod png_io;
mod reader;

use std::path::PathBuf;

pub use png_io::{read as read_png, write_gray16, write_gray8, write_rgb8, Image};
pub use reader::{read_depth, Calibration, TumFrame, TumSequence};

/// What can go wrong reading or writing a TUM folder; each names the file (and line).
#[derive(Debug, thiserror::Error)]
pub enum TumError {
    /// OS error.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Error.
        source: std::io::Error,
    },
    /// A malformed line.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A file named in a list does not exist.
    #[error("{list}:{line}: names {missing}, which does not exist")]
    Missing {
        /// List file.
        list: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Missing file.
        missing: PathBuf,
    },
    /// An image that cannot be decoded or has the wrong kind.
    #[error("{path}: {message}")]
    Image {
        /// File.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No frame pairs.
    #[error("{0}: no RGB–depth pairs found")]
    NoFrames(PathBuf),
    /// Intrinsics unknown.
    #[error("{0}")]
    Calibration(String),
}
