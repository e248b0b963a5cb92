//! `dfinenet sim` end to end: writes a readable TUM folder; bad arguments get clear errors.

use std::process::Command;

use dfinenet_sim::tum::TumSequence;

fn dfinenet() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dfinenet"))
}

#[test]
fn sim_writes_a_tum_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seq");
    let status = dfinenet()
        .args(["sim", "--out", out.to_str().unwrap(), "--frames", "3", "--seed", "4", "--scene", "corridor"])
        .args(["--motion", "aerial", "--sensor", "paper,lidar16", "--intrinsics", "160,120,130,130,79.5,59.5"])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    assert!(String::from_utf8_lossy(&status.stdout).contains("wrote 3 frames"));
    let seq = TumSequence::open(&out, None).unwrap();
    assert_eq!(seq.frames.len(), 3);
    assert_eq!(seq.sensors, vec!["lidar16", "paper"]);
    assert_eq!((seq.calibration.camera.width, seq.calibration.camera.height), (160, 120));
    assert!(std::fs::read_to_string(out.join("simulation.txt")).unwrap().contains("motion aerial"));
}

#[test]
fn bad_arguments_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    for (args, needle) in [
        (vec!["--sensor", "sonar"], "--sensor 'sonar'"),
        (vec!["--intrinsics", "1,2,3"], "--intrinsics '1,2,3'"),
        (vec!["--scene", "moon"], "moon"),
        (vec!["--frames", "0"], "frames"),
        (vec!["--depth-factor=-1"], "depth factor"),
    ] {
        let o = dfinenet().args(["sim", "--out", out.to_str().unwrap()]).args(&args).output().unwrap();
        assert!(!o.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: '{err}' does not mention '{needle}'");
    }
}
