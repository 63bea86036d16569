//! Who may ask: the token comparison, the loopback Host rule and the query string
//! the token may come in.

use std::net::IpAddr;

/// Compare without stopping at the first difference (the token is a secret).
pub fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Does a Host header name the loopback? (On the loopback, anything else is a page
/// elsewhere that resolved its own name to 127.0.0.1: DNS rebinding.)
pub fn is_loopback_host(host: &str) -> bool {
    let name = match host.strip_prefix('[') {
        Some(rest) => rest.split(']').next().unwrap_or(""),
        None => host.rsplit_once(':').map_or(host, |(h, _)| h),
    };
    name.eq_ignore_ascii_case("localhost")
        || name.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// `name=value` pairs, percent-decoded (`+` is a space); the error is a 400's text.
pub fn parse_query(q: &str) -> Result<Vec<(String, String)>, &'static str> {
    q.split('&')
        .filter(|kv| !kv.is_empty())
        .map(|kv| {
            let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
            Ok((percent_decode(k)?, percent_decode(v)?))
        })
        .collect()
}

fn percent_decode(s: &str) -> Result<String, &'static str> {
    const BAD: &str = "bad percent-encoding";
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'%' => {
                let hex = s.get(i + 1..i + 3).ok_or(BAD)?;
                out.push(u8::from_str_radix(hex, 16).map_err(|_| BAD)?);
                i += 3;
            }
            b'+' => {
                out.push(b' ');
                i += 1;
            }
            c => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).map_err(|_| BAD)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queries_decode() {
        let q = parse_query("token=a%2Bb+c&x=&y").unwrap();
        assert_eq!(
            q,
            vec![
                ("token".into(), "a+b c".into()),
                ("x".into(), "".into()),
                ("y".into(), "".into())
            ]
        );
        assert!(parse_query("t=%zz").is_err());
        assert!(parse_query("t=%4").is_err());
    }

    #[test]
    fn hosts_that_name_the_loopback() {
        for h in [
            "127.0.0.1:8080",
            "localhost:1",
            "LOCALHOST",
            "[::1]:80",
            "127.0.0.2",
        ] {
            assert!(is_loopback_host(h), "{h}");
        }
        for h in ["evil.example:8080", "10.0.0.1:80", "", "[::2]:80"] {
            assert!(!is_loopback_host(h), "{h}");
        }
        assert!(same(b"secret-token", b"secret-token"));
        assert!(!same(b"secret-token", b"secret-tokeN"));
        assert!(!same(b"secret", b"secret-token"));
    }
}
