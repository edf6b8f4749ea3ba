//! The resource location of fmi2Instantiate: a `file:` URI to the unzipped `resources/` folder.

use std::path::PathBuf;

/// Parses `file:///abs/path`, `file://localhost/abs/path` and `file:/abs/path` with
/// percent-encoding into a local path.
pub fn file_uri_to_path(uri: &str) -> Result<PathBuf, String> {
    let rest = uri
        .strip_prefix("file:")
        .or_else(|| uri.strip_prefix("FILE:"))
        .ok_or_else(|| format!("resource location '{uri}' is not a file: URI"))?;
    let path = if let Some(authority_and_path) = rest.strip_prefix("//") {
        let slash = authority_and_path
            .find('/')
            .unwrap_or(authority_and_path.len());
        let (authority, path) = authority_and_path.split_at(slash);
        if !(authority.is_empty() || authority.eq_ignore_ascii_case("localhost")) {
            return Err(format!(
                "resource location '{uri}' names the remote host '{authority}'"
            ));
        }
        path
    } else {
        rest
    };
    if !path.starts_with('/') {
        return Err(format!("resource location '{uri}' is not an absolute path"));
    }
    let decoded = percent_decode(path)
        .ok_or_else(|| format!("resource location '{uri}' has a malformed percent-encoding"))?;
    Ok(PathBuf::from(decoded))
}

fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = s.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_three_forms() {
        let want = PathBuf::from("/tmp/a b/resources");
        assert_eq!(
            file_uri_to_path("file:///tmp/a%20b/resources").unwrap(),
            want
        );
        assert_eq!(file_uri_to_path("file:/tmp/a%20b/resources").unwrap(), want);
        assert_eq!(
            file_uri_to_path("file://localhost/tmp/a%20b/resources").unwrap(),
            want
        );
        assert_eq!(
            file_uri_to_path("file:///tmp/%C3%A9t%C3%A9").unwrap(),
            PathBuf::from("/tmp/été")
        );
    }

    #[test]
    fn rejects_what_is_not_a_local_file() {
        assert!(file_uri_to_path("http://x/y").is_err());
        assert!(file_uri_to_path("file://server/share").is_err());
        assert!(file_uri_to_path("file:relative/path").is_err());
        assert!(file_uri_to_path("file:///bad%2").is_err());
        assert!(file_uri_to_path("file:///bad%zz").is_err());
        assert!(file_uri_to_path("file:///bad%ff").is_err());
    }
}
