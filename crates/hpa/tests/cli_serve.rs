//! `hpa serve` as a process: it binds loopback by default, prints its address, answers HTTP on
//! it (page and API), refuses a bad bind address, and stops on SIGTERM.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod common;

struct Server {
    child: Child,
    addr: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start() -> Server {
    let mut child = common::command()
        .args(["serve", "--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hpa serve");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|s| s.split('/').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    Server { child, addr }
}

/// One HTTP/1.1 request; returns (status, body).
fn http(addr: &str, method: &str, path: &str, body: &str) -> (u16, String) {
    http_host(addr, addr, method, path, body)
}

/// One HTTP/1.1 request with the given `Host` header.
fn http_host(addr: &str, host: &str, method: &str, path: &str, body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    let status = resp[9..12].parse().unwrap();
    let body = resp.split_once("\r\n\r\n").map(|x| x.1).unwrap_or("");
    (status, body.to_string())
}

#[test]
fn serve_binds_loopback_and_answers_the_page_and_the_api() {
    let server = start();
    assert!(server.addr.starts_with("127.0.0.1:"), "{}", server.addr);
    let (status, page) = http(&server.addr, "GET", "/", "");
    assert_eq!(status, 200);
    assert!(page.contains("hydrocortisone dosing assistant"));
    let (status, body) = http(
        &server.addr,
        "POST",
        "/api/recommend",
        r#"{"patient": "primary", "reference": 10, "days": 2, "compare": false, "sample_min": 60}"#,
    );
    assert_eq!(status, 200, "{body}");
    assert!(body.contains("\"schedule\""), "{body}");
    let (status, body) = http(
        &server.addr,
        "POST",
        "/api/recommend",
        r#"{"patient": "x"}"#,
    );
    assert_eq!(status, 400, "{body}");
}

#[cfg(unix)]
#[test]
fn serve_stops_on_sigterm() {
    let mut server = start();
    let pid = server.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    for _ in 0..100 {
        if let Some(status) = server.child.try_wait().unwrap() {
            assert!(status.success(), "{status}");
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("hpa serve did not stop within 5 s of SIGTERM");
}

#[test]
fn serve_rejects_a_bad_bind_address() {
    let o = common::command()
        .args(["serve", "--bind", "localhost:80"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--bind"));
}
