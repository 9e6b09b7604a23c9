//! Buffers (glTF 2.0 §3.6.1): the GLB BIN chunk, data URIs and files, each file read once.

use std::collections::HashMap;
use std::sync::Arc;

use serde_json::Value;

use crate::accessor::Buf;
use crate::error::{Error, Result};
use crate::json::{self, Obj};
use crate::source::{self, Fetcher, Uri};
use crate::LoadOptions;

use super::each;

/// The bytes of every buffer, cut to its `byteLength`, and the input's size so far (the
/// JSON, the BIN chunk and every buffer read; the decoding budget scales with it).
pub(super) fn read_buffers<'a>(
    root: &Obj,
    container: &source::Container<'a>,
    options: &LoadOptions,
    fetcher: &Fetcher,
) -> Result<(Vec<Buf<'a>>, u64)> {
    let mut buffers: Vec<Buf<'_>> = Vec::new();
    // Files already read, by resolved path: each is read (and counted) once.
    let mut files: HashMap<String, Arc<[u8]>> = HashMap::new();
    // Each file is read up to the largest byteLength of the buffers naming it.
    let mut wanted: HashMap<String, u64> = HashMap::new();
    for v in json::array(root, "buffers", "")? {
        let Some(o) = v.as_object() else { continue };
        let (Some(uri), Some(len)) = (
            o.get("uri").and_then(Value::as_str),
            o.get("byteLength").and_then(Value::as_u64),
        ) else {
            continue;
        };
        if let Ok(Uri::Path(p)) = source::parse_uri(uri, options.allow_outside_paths) {
            let w = wanted.entry(p).or_insert(0);
            *w = (*w).max(len.min(options.max_file_bytes));
        }
    }
    let mut input_bytes = container.json.len() as u64;
    for item in each(root, "buffers")? {
        let (i, path, o) = item?;
        let len = json::req_u64(o, "byteLength", &path)?;
        let data: Buf<'_> = match json::opt_str(o, "uri", &path)? {
            None => {
                let bin = container.bin.filter(|_| i == 0).ok_or_else(|| {
                    Error::invalid(&path, "has no uri and is not the GLB BIN chunk")
                })?;
                input_bytes = input_bytes.saturating_add(bin.len() as u64);
                Buf::Borrowed(bin)
            }
            Some(uri) => {
                let upath = format!("{path}.uri");
                match source::parse_uri(uri, options.allow_outside_paths)
                    .map_err(|m| Error::invalid(&upath, m))?
                {
                    Uri::Data { bytes, .. } => {
                        input_bytes = input_bytes.saturating_add(bytes.len() as u64);
                        let n = bytes.len();
                        Buf::Shared(bytes.into(), n)
                    }
                    Uri::Path(p) => {
                        if len > options.max_file_bytes {
                            return Err(Error::invalid(
                                &path,
                                format!("byteLength {len} exceeds LoadOptions::max_file_bytes"),
                            ));
                        }
                        let bytes = match files.get(&p) {
                            Some(b) => b.clone(),
                            None => {
                                // Reads are capped; a file longer than needed is cut.
                                let cap = wanted.get(&p).copied().unwrap_or(len);
                                let b: Arc<[u8]> = fetcher
                                    .fetch(&p, cap, true)
                                    .map_err(|m| Error::invalid(&upath, m))?
                                    .into();
                                input_bytes = input_bytes.saturating_add(b.len() as u64);
                                files.insert(p, b.clone());
                                b
                            }
                        };
                        let n = bytes.len();
                        Buf::Shared(bytes, n)
                    }
                }
            }
        };
        if (data.len() as u64) < len {
            return Err(Error::invalid(
                format!("{path}.byteLength"),
                format!("is {len} but the data has only {} bytes", data.len()),
            ));
        }
        let data = match data {
            Buf::Borrowed(b) => Buf::Borrowed(&b[..len as usize]),
            Buf::Shared(a, _) => Buf::Shared(a, len as usize),
        };
        buffers.push(data);
    }
    Ok((buffers, input_bytes))
}
