//! Who may ask: the token comparison, the loopback Host rule and the query string
//! the token may come in.

use std::collections::HashMap;
use std::net::IpAddr;
use std::path::Path;

use crate::data::annotations::check_annotator;
use crate::data::{At, DataError};

/// A per-annotator token is at least this long: it is the only credential.
pub const MIN_PERSONAL_TOKEN: usize = 16;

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

/// Whether `token` has at least `min` characters, all printable, none a space.
pub fn strong_enough(token: &str, min: usize) -> bool {
    token.len() >= min && token.bytes().all(|b| b.is_ascii_graphic())
}

/// `--annotators FILE`: one `name<TAB>token` per line (`#` starts a comment line,
/// blank lines are skipped), in file order. Names are annotator names, tokens at
/// least [`MIN_PERSONAL_TOKEN`] printable characters without spaces; a name or a
/// token given twice is an error naming both lines.
pub fn read_annotators(path: &Path) -> Result<Vec<(String, String)>, DataError> {
    let text = std::fs::read_to_string(path).at(path)?;
    let mut out = Vec::new();
    let (mut names, mut tokens) = (HashMap::new(), HashMap::new());
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let bad = |msg: String| DataError::new(path, format!("line {n}: {msg}"));
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((name, token)) = line.split_once('\t') else {
            return Err(bad("expected NAME<TAB>TOKEN".into()));
        };
        check_annotator(name).map_err(bad)?;
        if !strong_enough(token, MIN_PERSONAL_TOKEN) {
            return Err(bad(format!(
                "{name}'s token must be at least {MIN_PERSONAL_TOKEN} printable characters without spaces"
            )));
        }
        if let Some(first) = names.insert(name.to_string(), n) {
            return Err(bad(format!(
                "{name} is named again (first on line {first})"
            )));
        }
        if let Some(first) = tokens.insert(token.to_string(), n) {
            return Err(bad(format!("the token of line {first} is given again")));
        }
        out.push((name.to_string(), token.to_string()));
    }
    if out.is_empty() {
        return Err(DataError::new(
            path,
            "no annotators: expected NAME<TAB>TOKEN lines",
        ));
    }
    Ok(out)
}

/// Whose token `given` is: compared with every entry, each without stopping at the
/// first difference, so the time says nothing of which was close.
pub fn token_owner<'a>(people: &'a [(String, String)], given: &str) -> Option<&'a str> {
    let mut owner = None;
    for (name, token) in people {
        if same(given.as_bytes(), token.as_bytes()) {
            owner = Some(name.as_str());
        }
    }
    owner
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

    #[test]
    fn annotators_files_name_people_and_their_tokens() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("people.tsv");
        let write = |text: &str| std::fs::write(&path, text).unwrap();
        write("# the team\nalice\t0123456789abcdef\n\nbob\tfedcba9876543210-x\r\n");
        let people = read_annotators(&path).unwrap();
        assert_eq!(
            people,
            vec![
                ("alice".to_string(), "0123456789abcdef".to_string()),
                ("bob".to_string(), "fedcba9876543210-x".to_string())
            ]
        );
        assert_eq!(token_owner(&people, "fedcba9876543210-x"), Some("bob"));
        assert_eq!(token_owner(&people, "0123456789abcdeF"), None);
        assert_eq!(token_owner(&people, ""), None);
        for (text, needle) in [
            (
                "alice 0123456789abcdef\n",
                "line 1: expected NAME<TAB>TOKEN",
            ),
            ("../x\t0123456789abcdef\n", "line 1: annotator name"),
            (
                "alice\tshort\n",
                "line 1: alice's token must be at least 16",
            ),
            ("alice\t0123456789 abcdef\n", "without spaces"),
            (
                "alice\t0123456789abcdef\nalice\t0123456789abcdeg\n",
                "line 2: alice is named again (first on line 1)",
            ),
            (
                "alice\t0123456789abcdef\nbob\t0123456789abcdef\n",
                "line 2: the token of line 1 is given again",
            ),
            ("# nobody\n", "no annotators"),
        ] {
            write(text);
            let err = read_annotators(&path).unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains("people.tsv"), "{err}");
        }
    }
}
