//! `hpa serve` as a process: it binds loopback by default, prints its address, answers HTTP on
//! it (page and API), refuses a bad bind address, and stops on SIGTERM — within a second, also
//! while computations run, which it cancels; a computation past its time limit is stopped and
//! frees its slot; a full server makes room for a new client.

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
    start_with(&[])
}

fn start_with(extra: &[&str]) -> Server {
    let mut child = common::command()
        .args(["serve", "--port", "0"])
        .args(extra)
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

/// Whether the server has closed `s`: a read gives end of file or a reset within `wait`.
fn closed_by_server(s: &mut TcpStream, wait: Duration) -> bool {
    s.set_read_timeout(Some(wait)).unwrap();
    let mut buf = [0u8; 4096];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => continue, // an answer (e.g. 408) before the close
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return false;
            }
            Err(_) => return true,
        }
    }
}

/// Slow, idle and surplus clients on 127.0.0.1 only, bounded in number (at most 64 + 8
/// connections) and time (about 15 s): each is closed by the server, which keeps answering.
#[test]
fn serve_closes_slow_idle_and_surplus_connections_and_keeps_answering() {
    let server = start();
    assert!(server.addr.starts_with("127.0.0.1:"), "{}", server.addr);
    let connect = || {
        let s = TcpStream::connect(&server.addr).unwrap();
        s.set_write_timeout(Some(Duration::from_secs(5))).unwrap();
        s
    };
    // Headers that never end.
    let mut slow_headers: Vec<TcpStream> = (0..8)
        .map(|_| {
            let mut s = connect();
            s.write_all(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
                .unwrap();
            s
        })
        .collect();
    // A body that never arrives in full.
    let mut slow_body = connect();
    write!(
        slow_body,
        "POST /api/simulate HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\n\
         Content-Length: 100\r\n\r\n{{\"patient\"",
        server.addr
    )
    .unwrap();
    // One request answered, then the connection is kept alive and left idle.
    let mut idle = connect();
    write!(
        idle,
        "GET /api/presets HTTP/1.1\r\nHost: {}\r\n\r\n",
        server.addr
    )
    .unwrap();
    idle.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut first = [0u8; 12];
    idle.read_exact(&mut first).unwrap();
    assert_eq!(&first[9..12], b"200");
    // A cross-site form post is not read as JSON.
    let mut s = connect();
    write!(
        s,
        "POST /api/recommend HTTP/1.1\r\nHost: {}\r\nContent-Type: text/plain\r\n\
         Content-Length: 22\r\nConnection: close\r\n\r\n{{\"patient\": \"primary\"}}",
        server.addr
    )
    .unwrap();
    let mut resp = String::new();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.read_to_string(&mut resp).unwrap();
    assert!(resp.starts_with("HTTP/1.1 415"), "{resp}");
    // Fill the connection limit (64 in all with the ones above). A new client still gets its
    // answer: it closes the oldest connection that is not serving a request (here the first of
    // the endless headers), not itself — so connections reopened as fast as they are closed
    // cannot lock everyone out.
    let mut fillers: Vec<TcpStream> = (0..(64 - 10)).map(|_| connect()).collect();
    std::thread::sleep(Duration::from_millis(300));
    for _ in 0..3 {
        let (status, _) = http(&server.addr, "GET", "/api/presets", "");
        assert_eq!(status, 200, "a new client was locked out of a full server");
    }
    assert!(
        closed_by_server(&mut slow_headers[0], Duration::from_secs(2)),
        "the oldest idle connection made room"
    );
    // Past the header time limit (5 s) and the body time limit (10 s), every one is closed.
    std::thread::sleep(Duration::from_secs(11));
    for s in slow_headers.iter_mut().chain(fillers.iter_mut()) {
        assert!(
            closed_by_server(s, Duration::from_secs(2)),
            "a slow-header connection stayed open"
        );
    }
    assert!(
        closed_by_server(&mut idle, Duration::from_secs(2)),
        "the idle connection stayed open"
    );
    assert!(
        closed_by_server(&mut slow_body, Duration::from_secs(2)),
        "the slow body stayed open"
    );
    let (status, _) = http(&server.addr, "GET", "/api/presets", "");
    assert_eq!(status, 200);
}

/// The request that held every computation slot for minutes: a legal stiff patient
/// (`params.w1 = 600`), 48 doses a day for 14 days.
fn stiff_fit() -> String {
    let regimen: Vec<String> = (0..48)
        .map(|i| format!("{:02}:{:02}=0.5", i / 2, 30 * (i % 2)))
        .collect();
    serde_json::json!({
        "patient": "primary-hc", "kinetics": "linear", "params": {"w1": 600},
        "regimen": regimen.join(","), "days": 14,
        "measurements": [{"day": 14, "clock": "08:00", "cortisol_ug_dl": 5},
                         {"day": 14, "clock": "12:00", "cortisol_ug_dl": 6},
                         {"day": 14, "clock": "18:00", "cortisol_ug_dl": 4},
                         {"day": 14, "clock": "22:00", "cortisol_ug_dl": 3}]
    })
    .to_string()
}

/// Two stiff fits hold both computation slots; past the (here 3 s) time limit each is answered
/// 503 and its work stops, so `/api/recommend` is answered within 2 s of them.
#[test]
fn a_timed_out_computation_stops_and_frees_its_slot() {
    let server = start_with(&["--compute-timeout", "3"]);
    let addr = server.addr.clone();
    let fits: Vec<_> = (0..2)
        .map(|_| {
            let addr = addr.clone();
            std::thread::spawn(move || {
                let (status, body) = http(&addr, "POST", "/api/fit", &stiff_fit());
                (status, body, std::time::Instant::now())
            })
        })
        .collect();
    let answered: Vec<_> = fits.into_iter().map(|f| f.join().unwrap()).collect();
    for (status, body, _) in &answered {
        assert_eq!(*status, 503, "{body}");
        assert!(body.contains("was stopped"), "{body}");
    }
    let last = answered.iter().map(|a| a.2).max().unwrap();
    let (status, body) = http(
        &addr,
        "POST",
        "/api/recommend",
        r#"{"patient": "primary", "reference": 10, "days": 1, "compare": false}"#,
    );
    let after = last.elapsed();
    assert_eq!(status, 200, "{body}");
    eprintln!(
        "/api/recommend answered {:.2} s after the timed-out fits",
        after.as_secs_f64()
    );
    assert!(after < Duration::from_secs(2), "{after:?}");
}

#[cfg(unix)]
#[test]
fn sigterm_ends_the_server_within_a_second_while_it_computes() {
    let mut server = start();
    let addr = server.addr.clone();
    let fits: Vec<_> = (0..2)
        .map(|_| {
            let addr = addr.clone();
            std::thread::spawn(move || http(&addr, "POST", "/api/fit", &stiff_fit()))
        })
        .collect();
    std::thread::sleep(Duration::from_millis(1500));
    let pid = server.child.id().to_string();
    let sent = std::time::Instant::now();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let status = loop {
        if let Some(s) = server.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            sent.elapsed() < Duration::from_secs(5),
            "still running 5 s after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = sent.elapsed();
    eprintln!(
        "hpa serve ended {:.3} s after SIGTERM with two fits running",
        took.as_secs_f64()
    );
    assert!(status.success(), "{status}");
    assert!(took < Duration::from_secs(1), "{took:?}");
    for f in fits {
        let (status, body) = f.join().unwrap();
        assert_eq!(status, 503, "{body}");
        assert!(body.contains("stopping"), "{body}");
    }
}

/// A POST whose body is not declared JSON is answered 415 before its body is read: no wait for
/// a body that never comes. HTTP/1.1 without `Host` is 400; HTTP/1.0 may omit it.
#[test]
fn content_type_and_host_are_checked_before_the_body() {
    let server = start();
    let mut s = TcpStream::connect(&server.addr).unwrap();
    write!(
        s,
        "POST /api/fit HTTP/1.1\r\nHost: {}\r\nContent-Type: text/plain\r\nContent-Length: 100\r\n\r\n{{",
        server.addr
    )
    .unwrap();
    s.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    let mut head = [0u8; 12];
    let sent = std::time::Instant::now();
    s.read_exact(&mut head)
        .expect("an answer before the body time limit");
    assert_eq!(&head[9..12], b"415");
    assert!(sent.elapsed() < Duration::from_secs(3));
    for (version, want) in [("HTTP/1.1", "400"), ("HTTP/1.0", "200")] {
        let mut s = TcpStream::connect(&server.addr).unwrap();
        write!(s, "GET /api/presets {version}\r\nConnection: close\r\n\r\n").unwrap();
        let mut resp = String::new();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        s.read_to_string(&mut resp).unwrap();
        assert_eq!(&resp[9..12], want, "{version}: {resp}");
    }
}

/// `--bind ::ffff:127.0.0.1` is loopback: no warning, and the rebinding guard is on.
#[test]
fn an_ipv4_mapped_loopback_bind_keeps_the_guard() {
    let mut child = common::command()
        .args(["serve", "--port", "0", "--bind", "::ffff:127.0.0.1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let port = line
        .split("]:")
        .nth(1)
        .and_then(|x| x.split('/').next())
        .unwrap_or_else(|| panic!("no port in {line:?}"))
        .to_string();
    let server = Server {
        child,
        addr: format!("127.0.0.1:{port}"),
    };
    let (status, _) = http_host(&server.addr, "evil.example", "GET", "/api/presets", "");
    assert_eq!(status, 421);
    let (status, _) = http(&server.addr, "GET", "/api/presets", "");
    assert_eq!(status, 200);
}
