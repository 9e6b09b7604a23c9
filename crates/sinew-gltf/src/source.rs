//! Where the bytes come from: the GLB container, `data:` URIs, and external files through a
//! resolver, with every length checked and every URI confined to the asset's folder.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use base64::Engine as _;

use crate::error::{Error, Result};

/// A function that returns the bytes of an external resource, given its URI already
/// percent-decoded and checked to be a relative path inside the asset's folder (or anything,
/// with [`LoadOptions::allow_outside_paths`](crate::LoadOptions::allow_outside_paths)).
///
/// Engines with virtual file systems pass one in [`LoadOptions::resolver`](crate::LoadOptions::resolver).
pub type Resolver = Arc<dyn Fn(&str) -> std::result::Result<Vec<u8>, String> + Send + Sync>;

/// The JSON and BIN parts of a glTF file.
pub(crate) struct Container<'a> {
    pub json: &'a [u8],
    pub bin: Option<&'a [u8]>,
}

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
}

/// Splits a GLB (glTF 2.0 §4.4 "Binary glTF Layout") or returns the bytes as JSON text.
pub(crate) fn split(bytes: &[u8]) -> Result<Container<'_>> {
    if !bytes.starts_with(GLB_MAGIC) {
        // A UTF-8 byte order mark is not allowed but harmless.
        let json = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        if json.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
            return Err(Error::invalid(
                "GLB header",
                "the file is neither GLB (magic \"glTF\") nor a JSON object",
            ));
        }
        return Ok(Container { json, bin: None });
    }
    let glb = |m: String| Error::invalid("GLB header", m);
    if bytes.len() < 12 {
        return Err(glb(format!(
            "file is {} bytes, shorter than the 12-byte header",
            bytes.len()
        )));
    }
    let version = u32_at(bytes, 4);
    if version != 2 {
        return Err(glb(format!("version is {version}, only 2 is supported")));
    }
    let length = u32_at(bytes, 8) as usize;
    if length < 12 {
        return Err(glb(format!("length {length} is smaller than the header")));
    }
    if length > bytes.len() {
        return Err(glb(format!(
            "length {length} exceeds the file size {}",
            bytes.len()
        )));
    }
    // Bytes past `length` are ignored.
    let data = &bytes[..length];
    let mut at = 12usize;
    let mut json = None;
    let mut bin = None;
    let mut chunk = 0usize;
    while at < data.len() {
        let path = format!("GLB chunk {chunk}");
        if data.len() - at < 8 {
            return Err(Error::invalid(path, "truncated chunk header"));
        }
        let len = u32_at(data, at) as usize;
        let kind = u32_at(data, at + 4);
        let start = at + 8;
        let end = start
            .checked_add(len)
            .filter(|&e| e <= data.len())
            .ok_or_else(|| {
                Error::invalid(
                    &path,
                    format!(
                        "chunk length {len} runs past the end of the file ({} bytes left)",
                        data.len() - start
                    ),
                )
            })?;
        let body = &data[start..end];
        match (chunk, kind) {
            (0, CHUNK_JSON) => json = Some(body),
            (0, _) => {
                return Err(Error::invalid(
                    path,
                    format!("the first chunk must be JSON, found type 0x{kind:08X}"),
                ))
            }
            (1, CHUNK_BIN) => bin = Some(body),
            (_, CHUNK_JSON | CHUNK_BIN) => {
                return Err(Error::invalid(path, "a second JSON or misplaced BIN chunk"))
            }
            _ => {} // unknown chunk types are skipped (§4.4.3)
        }
        chunk += 1;
        // Chunks are 4-byte aligned; a missing final padding is tolerated.
        at = end + (4 - end % 4) % 4;
    }
    let json = json.ok_or_else(|| glb("no JSON chunk".into()))?;
    Ok(Container { json, bin })
}

/// A URI after decoding: embedded bytes, or a path to fetch.
pub(crate) enum Uri {
    Data {
        mime: Option<String>,
        bytes: Vec<u8>,
    },
    Path(String),
}

/// Decodes a `data:` URI or checks and percent-decodes a relative path (RFC 3986 §2.1).
pub(crate) fn parse_uri(uri: &str, allow_outside: bool) -> std::result::Result<Uri, String> {
    // Compared as bytes: the fifth byte of a URI may fall inside a multi-byte character
    // (`"模型.bin"`), where slicing the `str` would panic.
    if uri
        .as_bytes()
        .get(..5)
        .is_some_and(|p| p.eq_ignore_ascii_case(b"data:"))
    {
        // The first five bytes are ASCII, so byte 5 is a character boundary.
        let rest = &uri[5..];
        let comma = rest.find(',').ok_or("data URI without ','")?;
        let (header, payload) = (&rest[..comma], &rest[comma + 1..]);
        let (mime, is_base64) = match header.strip_suffix(";base64") {
            Some(m) => (m, true),
            None => (header, false),
        };
        let mime = mime
            .split(';')
            .next()
            .filter(|m| !m.is_empty())
            .map(str::to_owned);
        let bytes = if is_base64 {
            base64::engine::general_purpose::STANDARD
                .decode(payload.trim_end())
                .map_err(|e| format!("invalid base64 in data URI: {e}"))?
        } else {
            percent_encoding::percent_decode_str(payload).collect()
        };
        return Ok(Uri::Data { mime, bytes });
    }
    // A scheme is letters, digits, `+`, `-`, `.` before the first `:` (RFC 3986 §3.1).
    let mut path_part = uri;
    if let Some(colon) = uri.find(':') {
        let scheme = &uri[..colon];
        let is_scheme = !scheme.is_empty()
            && scheme.starts_with(|c: char| c.is_ascii_alphabetic())
            && scheme
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'));
        if is_scheme && scheme.len() > 1 {
            if !scheme.eq_ignore_ascii_case("file") {
                return Err(format!("URI scheme `{scheme}:` is not supported"));
            }
            if !allow_outside {
                return Err("`file:` URIs are refused (absolute path; see LoadOptions::allow_outside_paths)".into());
            }
            path_part = uri[colon + 1..].trim_start_matches("//");
            if !path_part.starts_with('/') {
                path_part = &uri[colon + 1..];
            }
        }
    }
    let decoded = percent_encoding::percent_decode_str(path_part)
        .decode_utf8()
        .map_err(|_| "percent-encoded bytes are not valid UTF-8".to_owned())?
        .into_owned();
    if decoded.contains('\0') {
        return Err("URI contains a NUL byte".into());
    }
    if !allow_outside {
        let b = decoded.as_bytes();
        let absolute = decoded.starts_with('/')
            || decoded.starts_with('\\')
            || (b.len() >= 2 && b[0].is_ascii_alphabetic() && b[1] == b':');
        if absolute {
            return Err(format!(
                "`{decoded}` is an absolute path (see LoadOptions::allow_outside_paths)"
            ));
        }
        let mut depth = 0i64;
        for part in decoded.split(['/', '\\']) {
            match part {
                "" | "." => {}
                ".." => {
                    depth -= 1;
                    if depth < 0 {
                        return Err(format!(
                            "`{decoded}` escapes the asset's folder (see LoadOptions::allow_outside_paths)"
                        ));
                    }
                }
                _ => depth += 1,
            }
        }
    }
    Ok(Uri::Path(decoded))
}

/// How external resources are fetched.
pub(crate) enum Fetcher {
    /// No external access (bytes given without a resolver).
    None,
    /// Files relative to a folder, reads capped.
    Dir(PathBuf),
    /// The caller's resolver.
    Custom(Resolver),
}

impl Fetcher {
    /// Fetches `path`: at most `cap` bytes; a longer resource is cut to `cap` when
    /// `truncate` (a buffer's `byteLength`), else refused.
    pub(crate) fn fetch(
        &self,
        path: &str,
        cap: u64,
        truncate: bool,
    ) -> std::result::Result<Vec<u8>, String> {
        let mut bytes = match self {
            Fetcher::None => {
                return Err(
                    "external resource, but no resolver was given (LoadOptions::resolver)".into(),
                )
            }
            Fetcher::Dir(dir) => read_capped(&dir.join(path), cap, truncate)?,
            Fetcher::Custom(f) => f(path)?,
        };
        if truncate && bytes.len() as u64 > cap {
            bytes.truncate(cap as usize);
        }
        if bytes.len() as u64 > cap {
            return Err(format!(
                "resource is larger than the {cap}-byte limit (LoadOptions::max_file_bytes)"
            ));
        }
        Ok(bytes)
    }
}

/// Reads at most `cap` bytes of a file; more is an error unless `truncate` (so that
/// `/dev/zero` or a huge file cannot exhaust memory).
pub(crate) fn read_capped(
    path: &Path,
    cap: u64,
    truncate: bool,
) -> std::result::Result<Vec<u8>, String> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Ok(meta) = file.metadata() {
        if meta.is_dir() {
            return Err(format!("{} is a directory", path.display()));
        }
    }
    let mut bytes = Vec::new();
    file.take(cap.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() as u64 > cap {
        if !truncate {
            return Err(format!(
                "{} is larger than the {cap}-byte limit (LoadOptions::max_file_bytes)",
                path.display()
            ));
        }
        bytes.truncate(cap as usize);
    }
    Ok(bytes)
}

/// MIME type guessed from a file name's extension.
pub(crate) fn mime_from_path(path: &str) -> Option<String> {
    let ext = path.rsplit('.').next()?.to_ascii_lowercase();
    Some(
        match ext.as_str() {
            "png" => "image/png",
            "jpg" | "jpeg" => "image/jpeg",
            "webp" => "image/webp",
            "ktx2" => "image/ktx2",
            "dds" => "image/vnd-ms.dds",
            _ => return None,
        }
        .to_owned(),
    )
}

/// MIME type guessed from an image's first bytes.
pub(crate) fn mime_from_bytes(bytes: &[u8]) -> Option<String> {
    let m = if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        "image/png"
    } else if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        "image/jpeg"
    } else if bytes.len() >= 12 && &bytes[..4] == b"RIFF" && &bytes[8..12] == b"WEBP" {
        "image/webp"
    } else if bytes.starts_with(b"\xABKTX 20\xBB") {
        "image/ktx2"
    } else {
        return None;
    };
    Some(m.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(uri: &str) -> std::result::Result<String, String> {
        match parse_uri(uri, false)? {
            Uri::Path(p) => Ok(p),
            Uri::Data { .. } => Err("data".into()),
        }
    }

    #[test]
    fn relative_paths_are_percent_decoded() {
        assert_eq!(path("a%20b/c.bin").unwrap(), "a b/c.bin");
        assert_eq!(path("x/../y.bin").unwrap(), "x/../y.bin");
    }

    #[test]
    fn escaping_absolute_and_schemes_are_refused() {
        for uri in [
            "../x.bin",
            "a/../../x.bin",
            "%2e%2e/x.bin",
            "/etc/passwd",
            "file:///etc/passwd",
            "C:/x.bin",
            "http://example.com/x.bin",
            "%FF.bin",
            "a%00b",
        ] {
            assert!(path(uri).is_err(), "{uri}");
        }
        assert!(matches!(parse_uri("../x.bin", true), Ok(Uri::Path(p)) if p == "../x.bin"));
        assert!(matches!(parse_uri("file:///tmp/x", true), Ok(Uri::Path(p)) if p == "/tmp/x"));
    }

    #[test]
    fn multi_byte_characters_around_the_fifth_byte_are_paths() {
        // Each has a character that straddles byte 5, where the `data:` check looks.
        for uri in [
            "模型.bin",
            "abcdé.bin",
            "abc模型",
            "\u{1F600}\u{1F600}.bin",
            "data\u{e9}",
        ] {
            assert!(matches!(path(uri), Ok(p) if p == uri), "{uri}");
        }
        assert!(matches!(
            parse_uri("DATA:,\u{e9}", false),
            Ok(Uri::Data { bytes, .. }) if bytes == "\u{e9}".as_bytes()
        ));
    }

    #[test]
    fn data_uris_decode() {
        let Ok(Uri::Data { mime, bytes }) =
            parse_uri("data:application/octet-stream;base64,AQID", false)
        else {
            panic!()
        };
        assert_eq!(mime.as_deref(), Some("application/octet-stream"));
        assert_eq!(bytes, [1, 2, 3]);
        assert!(parse_uri("data:;base64,@@@", false).is_err());
    }

    #[test]
    fn glb_lengths_are_checked() {
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(28u32.to_le_bytes());
        glb.extend(8u32.to_le_bytes());
        glb.extend(CHUNK_JSON.to_le_bytes());
        glb.extend(b"{}      ");
        assert_eq!(split(&glb).unwrap().json, b"{}      ");
        let mut bad = glb.clone();
        bad[8] = 200;
        assert!(split(&bad).is_err());
        let mut bad = glb.clone();
        bad[12] = 99;
        assert!(split(&bad).is_err());
        assert!(split(&glb[..20]).is_err());
    }
}
