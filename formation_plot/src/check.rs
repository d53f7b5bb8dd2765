//! A small XML well-formedness checker for the SVG this crate writes (for tests: no external
//! parser is needed).
//!
//! It checks one root element, every element closed in order, tag and attribute names made of
//! name characters, attribute values quoted with `"` or `'` and unique per element, no raw `<`
//! in text or values, and every `&` starting a known entity (`&amp;`, `&lt;`, `&gt;`, `&quot;`,
//! `&apos;`, `&#N;`, `&#xH;`). Comments, `<?...?>` and `<!...>` declarations are skipped.
//! No DTD, namespaces or encodings are processed.

/// Checks `xml` (crate docs); returns the number of elements, or what is wrong and where
/// (byte offset).
pub fn well_formed(xml: &str) -> Result<usize, String> {
    let b = xml.as_bytes();
    let mut i = 0;
    let mut stack: Vec<&str> = Vec::new();
    let mut count = 0;
    let mut roots = 0;
    while i < b.len() {
        if b[i] != b'<' {
            let end = xml[i..].find('<').map_or(b.len(), |k| i + k);
            let chunk = &xml[i..end];
            if stack.is_empty() && !chunk.trim().is_empty() {
                return Err(format!("text outside the root element at {i}"));
            }
            entities(chunk, i)?;
            if chunk.contains("]]>") {
                return Err(format!("`]]>` in text at {i}"));
            }
            i = end;
            continue;
        }
        let rest = &xml[i..];
        if let Some(body) = rest.strip_prefix("<!--") {
            let k = body
                .find("-->")
                .ok_or(format!("unterminated comment at {i}"))?;
            i += 4 + k + 3;
            continue;
        }
        if rest.starts_with("<?") || rest.starts_with("<!") {
            let k = rest
                .find('>')
                .ok_or(format!("unterminated declaration at {i}"))?;
            i += k + 1;
            continue;
        }
        if let Some(body) = rest.strip_prefix("</") {
            let k = body
                .find('>')
                .ok_or(format!("unterminated end tag at {i}"))?;
            let name = body[..k].trim_end();
            let open = stack.pop().ok_or(format!("stray </{name}> at {i}"))?;
            if open != name {
                return Err(format!("<{open}> closed by </{name}> at {i}"));
            }
            i += 2 + k + 1;
            continue;
        }
        // start tag: name, attributes, optional `/`, `>`
        let (name, len, empty) = start_tag(rest, i)?;
        if stack.is_empty() {
            roots += 1;
            if roots > 1 {
                return Err(format!("second root element <{name}> at {i}"));
            }
        }
        count += 1;
        if !empty {
            stack.push(name);
        }
        i += len;
    }
    if let Some(open) = stack.last() {
        return Err(format!("unclosed <{open}> ({} open)", stack.len()));
    }
    if roots == 0 {
        return Err("no element".into());
    }
    Ok(count)
}

fn is_name_char(c: char) -> bool {
    c.is_alphanumeric() || matches!(c, '_' | '-' | '.' | ':')
}

/// Checks that every `&` of `text` (at byte `at`) starts a known entity.
fn entities(text: &str, at: usize) -> Result<(), String> {
    let mut rest = text;
    let mut off = at;
    while let Some(k) = rest.find('&') {
        let tail = &rest[k + 1..];
        let semi = tail
            .find(';')
            .ok_or(format!("`&` without `;` at {}", off + k))?;
        let ent = &tail[..semi];
        let ok = matches!(ent, "amp" | "lt" | "gt" | "quot" | "apos")
            || ent
                .strip_prefix("#x")
                .is_some_and(|h| !h.is_empty() && h.chars().all(|c| c.is_ascii_hexdigit()))
            || ent
                .strip_prefix('#')
                .is_some_and(|d| !d.is_empty() && d.chars().all(|c| c.is_ascii_digit()));
        if !ok {
            return Err(format!("unknown entity `&{ent};` at {}", off + k));
        }
        off += k + 1 + semi + 1;
        rest = &tail[semi + 1..];
    }
    Ok(())
}

/// Parses the start tag at the beginning of `s` (at byte `at`): its name, its length and
/// whether it is empty (`/>`).
fn start_tag(s: &str, at: usize) -> Result<(&str, usize, bool), String> {
    let body = &s[1..];
    let name_len = body
        .char_indices()
        .find(|&(_, c)| !is_name_char(c))
        .map_or(body.len(), |(k, _)| k);
    let name = &body[..name_len];
    if name.is_empty() || name.starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '.') {
        return Err(format!("bad tag name at {at}"));
    }
    let mut k = 1 + name_len;
    let mut seen: Vec<&str> = Vec::new();
    loop {
        let rest = &s[k..];
        let trimmed = rest.trim_start();
        let ws = rest.len() - trimmed.len();
        k += ws;
        if trimmed.starts_with("/>") {
            return Ok((name, k + 2, true));
        }
        if trimmed.starts_with('>') {
            return Ok((name, k + 1, false));
        }
        if trimmed.is_empty() {
            return Err(format!("unterminated <{name}> at {at}"));
        }
        if ws == 0 {
            return Err(format!(
                "no space before an attribute of <{name}> at {}",
                at + k
            ));
        }
        let alen = trimmed
            .char_indices()
            .find(|&(_, c)| !is_name_char(c))
            .map_or(trimmed.len(), |(j, _)| j);
        let attr = &trimmed[..alen];
        if attr.is_empty() {
            return Err(format!("bad attribute in <{name}> at {}", at + k));
        }
        if seen.contains(&attr) {
            return Err(format!(
                "duplicate attribute {attr} in <{name}> at {}",
                at + k
            ));
        }
        seen.push(attr);
        let rest = trimmed[alen..].trim_start();
        let rest = rest
            .strip_prefix('=')
            .ok_or(format!(
                "attribute {attr} of <{name}> without a value at {}",
                at + k
            ))?
            .trim_start();
        let quote = rest
            .chars()
            .next()
            .filter(|q| *q == '"' || *q == '\'')
            .ok_or(format!(
                "unquoted value of {attr} in <{name}> at {}",
                at + k
            ))?;
        let vlen = rest[1..].find(quote).ok_or(format!(
            "unterminated value of {attr} in <{name}> at {}",
            at + k
        ))?;
        let value = &rest[1..1 + vlen];
        if value.contains('<') {
            return Err(format!(
                "`<` in the value of {attr} in <{name}> at {}",
                at + k
            ));
        }
        entities(value, at + k)?;
        // advance past the value's closing quote
        let consumed = trimmed.len() - rest.len() + 1 + vlen + 1;
        k += consumed;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_well_formed_documents() {
        assert_eq!(well_formed("<svg><g/></svg>"), Ok(2));
        assert_eq!(
            well_formed(
                "<?xml version=\"1.0\"?>\n<!-- c -->\n<svg a=\"1\" b='2'>\n<text x=\"0\">a &amp; b &#215; &#xd7;</text>\n</svg>\n"
            ),
            Ok(2)
        );
    }

    #[test]
    fn rejects_what_a_parser_rejects() {
        for bad in [
            "<svg><g></svg>",
            "<svg><g/>",
            "</svg>",
            "<svg/><svg/>",
            "<svg x=1/>",
            "<svg x=\"1\" x=\"2\"/>",
            "<svg x=\"a<b\"/>",
            "<svg x=\"a & b\"/>",
            "<svg>a & b</svg>",
            "<svg>&nbsp;</svg>",
            "<svg x=\"1\"y=\"2\"/>",
            "<svg x=\"1/>",
            "<svg",
            "text<svg/>",
            "<svg/>text",
            "<1svg/>",
            "",
        ] {
            assert!(well_formed(bad).is_err(), "accepted {bad:?}");
        }
    }
}
