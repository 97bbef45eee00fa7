//! Output folders checked at start, so a program that cannot write fails before it works.

use std::path::Path;

use anyhow::{Context, Result};

use crate::exit::UsageContext;

/// Creates `dir` (and its parents) if missing and checks that a file can be created in it.
///
/// # Errors
/// A usage error (exit status 2) naming the folder and the cause.
pub fn writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the folder {}", dir.display()))
        .usage()?;
    let probe = dir.join(format!(".lhd-write-test-{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .with_context(|| format!("cannot write into the folder {}", dir.display()))
        .usage()?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exit::{Exit, classify};
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn missing_folders_are_made_and_unwritable_ones_refused() {
        let d = tempfile::tempdir().unwrap();
        let deep = d.path().join("a/b");
        writable_dir(&deep).unwrap();
        assert!(deep.is_dir());
        assert_eq!(
            std::fs::read_dir(&deep).unwrap().count(),
            0,
            "no probe left"
        );

        let file = d.path().join("file");
        std::fs::write(&file, b"x").unwrap();
        let e = writable_dir(&file.join("sub")).unwrap_err();
        assert_eq!(classify(&e), Exit::Usage);

        let ro = d.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        let probe = ro.join("p");
        // root ignores permissions: only check when they apply.
        if std::fs::write(&probe, b"").is_err() {
            let e = writable_dir(&ro).unwrap_err();
            assert!(
                crate::exit::chain_text(&e).contains("cannot write into"),
                "{e:#}"
            );
        } else {
            let _ = std::fs::remove_file(&probe);
        }
    }
}
