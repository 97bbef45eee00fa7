//! `Lcm::new` warns once, with the fix, when a URL asks for more receive buffer than the kernel
//! allows. Its own test binary: the warning is once per process.

use std::io::Write;
use std::sync::{Arc, Mutex};

use lcm::Lcm;
use lcm::udpm::{self, UdpmUrl};

#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl Write for Captured {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Captured {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.0.lock().unwrap()).into_owned()
    }
}

fn rmem_max() -> usize {
    std::fs::read_to_string(udpm::RMEM_MAX_PATH)
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn too_large_a_receive_buffer_is_reported_once_with_the_fix() {
    let out = Captured::default();
    let writer = out.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .finish();
    tracing::subscriber::with_default(subscriber, || {
        let max = rmem_max();
        let url = |n| {
            UdpmUrl::new(udpm::DEFAULT_GROUP, udpm::free_port())
                .with_recv_buf_size(n)
                .to_string()
        };

        let _ok = Lcm::new(Some(&url(max))).unwrap();
        assert_eq!(
            out.text(),
            "",
            "no warning when the kernel grants the request"
        );

        let too_big = max * 2;
        let _big = Lcm::new(Some(&url(too_big))).unwrap();
        let text = out.text();
        assert!(text.contains("WARN"), "{text}");
        assert!(
            text.contains(&format!("sudo sysctl -w net.core.rmem_max={too_big}")),
            "{text}"
        );
        assert!(text.contains(&max.to_string()), "{text}");

        let _again = Lcm::new(Some(&url(too_big))).unwrap();
        assert_eq!(out.text(), text, "the warning is given once per process");
    });
}
