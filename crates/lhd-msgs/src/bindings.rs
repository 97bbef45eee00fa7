//! `scripts/gen-bindings.sh` emits usable C, C++, Python and Java bindings of `lcmtypes/`.

use std::path::PathBuf;
use std::process::Command;

use lcm_codec::Message;

fn count(dir: &std::path::Path, ext: &str) -> usize {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .filter(|e| e.path().extension().is_some_and(|x| x == ext))
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn gen_bindings_emits_all_four_languages() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("bindings");
    let run = Command::new(root.join("scripts/gen-bindings.sh"))
        .arg(&out)
        .output()
        .expect("run gen-bindings.sh");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let n = crate::TYPES.len();
    assert_eq!(count(&out.join("c"), "c"), n);
    assert_eq!(count(&out.join("c"), "h"), n);
    assert_eq!(count(&out.join("cpp/lhd"), "hpp"), n);
    assert_eq!(
        count(&out.join("python/lhd"), "py"),
        n + 1,
        "one module per type and __init__.py"
    );
    assert_eq!(count(&out.join("java/lhd"), "java"), n);
    assert!(out.join("java/lhd_types.jar").is_file());

    // The C++ headers compile, and Python decodes a message we encoded.
    let mut cpp = String::new();
    for (name, _) in crate::TYPES {
        cpp.push_str(&format!("#include \"{}.hpp\"\n", name.replace('.', "/")));
    }
    cpp.push_str("int main() { lhd::point_cloud_t m; return m.getEncodedSize() > 0 ? 0 : 1; }\n");
    std::fs::write(tmp.path().join("all.cpp"), cpp).expect("write");
    let gxx = Command::new("g++")
        .arg("-fsyntax-only")
        .arg("-I")
        .arg(out.join("cpp"))
        .arg(tmp.path().join("all.cpp"))
        .output()
        .expect("run g++");
    assert!(
        gxx.status.success(),
        "{}",
        String::from_utf8_lossy(&gxx.stderr)
    );

    let cloud = crate::PointCloud {
        frame: "lidar".into(),
        num_points: 2,
        x: vec![1.5, -2.0],
        y: vec![0.25, 0.0],
        z: vec![3.0, 4.0],
        ..crate::PointCloud::default()
    };
    let bytes = cloud.encode().expect("encode");
    std::fs::write(tmp.path().join("cloud.bin"), &bytes).expect("write");
    let py = Command::new("python3")
        .arg("-c")
        .arg("import sys; sys.path.insert(0, sys.argv[1]); import lhd; m = lhd.point_cloud_t.decode(open(sys.argv[2], 'rb').read()); print(m.frame, m.num_points, list(m.x))")
        .arg(out.join("python"))
        .arg(tmp.path().join("cloud.bin"))
        .output()
        .expect("run python3");
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&py.stdout).trim(),
        "lidar 2 [1.5, -2.0]"
    );
}
