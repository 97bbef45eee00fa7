//! `lidar-publisher --scans DIR` on real PCL files (`tests/data/pcl/`: binary_compressed
//! organised clouds with NaN, PCD v.5 ASCII, binary PLY), and its folder errors: no readable
//! file is an error at start that names each file; `--loop` reads a bad file once.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm_codec::Message;
use lhd_msgs::PointCloud;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs a program to its end (at most `limit`).
fn run(args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(lhd_system_tests::bin("lidar-publisher"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("lidar-publisher starts");
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if let Ok(Some(_)) = child.try_wait() {
            return child.wait_with_output().unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    panic!(
        "lidar-publisher did not stop within {limit:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn every_pcl_fixture_is_published_from_a_scan_folder() {
    let dir = tempfile::tempdir().unwrap();
    let scans = dir.path().join("scans");
    std::fs::create_dir(&scans).unwrap();
    for e in std::fs::read_dir(root().join("tests/data/pcl")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "pcd" || x == "ply") {
            std::fs::copy(&p, scans.join(p.file_name().unwrap())).unwrap();
        }
    }
    let log = dir.path().join("pcl.lcmlog");
    let out = run(
        &[
            "--scans",
            scans.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
            "--start-utime",
            "1765432100000000",
        ],
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    // By name: bunny.pcd, car6.pcd, cube.ply, then the three depth frames (finite points).
    let want = [397, 10_031, 24, 271_575, 271_395, 271_328];
    let mut r = lcm_log::LogReader::open(&log).unwrap();
    let mut got = Vec::new();
    while let Some(item) = r.next_item().unwrap() {
        if let lcm_log::LogItem::Event(e) = item {
            let m = PointCloud::decode(&e.data).unwrap();
            assert!(m.x.iter().chain(&m.y).chain(&m.z).all(|v| v.is_finite()));
            got.push(m.num_points as usize);
        }
    }
    assert_eq!(got, want);
    let e = stderr(&out);
    assert!(e.contains("0 unreadable files"), "{e}");
    // 35625 + 35805 + 35872 NaN pixels of the organised frames.
    assert!(e.contains("107302 NaN points dropped"), "{e}");
}

#[test]
fn a_folder_without_a_readable_scan_is_an_error_at_start() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.pcd"), b"VERSION 0.7\nFIELDS x y z\n").unwrap();
    std::fs::write(
        dir.path().join("b.ply"),
        b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nend_header\n",
    )
    .unwrap();
    let d = dir.path().to_str().unwrap();
    for extra in [
        &["--out", "/nonexistent/never.lcmlog"][..],
        &["--loop", "--lcm-url", &lcm::udpm::test_url()][..],
    ] {
        let mut args = vec!["--scans", d];
        args.extend_from_slice(extra);
        let out = run(&args, Duration::from_secs(20));
        assert!(!out.status.success(), "{args:?}");
        let e = stderr(&out);
        assert!(e.contains(&format!("no readable scan in {d}")), "{e}");
        assert!(e.contains("a.pcd") && e.contains("b.ply"), "{e}");
    }
}

#[test]
fn loop_reads_a_bad_file_once_and_keeps_publishing_the_good_one() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        root().join("tests/data/pcl/cube.ply"),
        dir.path().join("a.ply"),
    )
    .unwrap();
    std::fs::write(dir.path().join("b.pcd"), b"garbage").unwrap();
    let url = lcm::udpm::test_url();
    let lcm = lcm::Lcm::new(Some(&url)).unwrap();
    let got: Rc<RefCell<Vec<PointCloud>>> = Rc::default();
    let g = got.clone();
    let _s = lcm
        .subscribe_msg::<PointCloud, _>("LIDAR_POINTS", move |_, m, _| {
            g.borrow_mut().push(m.expect("decodes"))
        })
        .unwrap();
    let child = Command::new(lhd_system_tests::bin("lidar-publisher"))
        .args([
            "--scans",
            dir.path().to_str().unwrap(),
            "--loop",
            "--rate",
            "20",
            "--duration",
            "1.5",
            "--lcm-url",
            &url,
        ])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(4) {
        lcm.handle_timeout(Duration::from_millis(20)).unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let got = got.borrow();
    // 1.5 s at 20 Hz: about 30 publications of the one good file.
    assert!(got.len() >= 15, "{} clouds", got.len());
    assert!(got.iter().all(|m| m.num_points == 24));
    let e = stderr(&out);
    assert_eq!(e.matches("skipping scan").count(), 1, "{e}");
    assert!(e.contains("1 unreadable files"), "{e}");
}
