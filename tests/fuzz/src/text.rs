//! Mutants of text inputs (states CSV, track JSON, launch YAML) and of safetensors model
//! files: byte flips, truncations, line duplication/deletion, numbers replaced by hostile
//! ones, structure edits (nesting, huge strings), and for models header-length, JSON-header
//! and tensor-data edits.

use crate::{Rng, HOSTILE_NUMBERS};

/// Byte ranges of the numbers in a text.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            || ((b[i] == b'-' || b[i] == b'.') && i + 1 < b.len() && b[i + 1].is_ascii_digit());
        if starts {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_digit() || b"+-.eE".contains(&b[i])) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// One to three mutations of a text; returns the names of the mutations.
pub fn mutate_text(text: &str, rng: &mut Rng) -> (String, String) {
    let mut t = text.to_string();
    let mut names = Vec::new();
    for _ in 0..1 + rng.below(3) {
        let (n, what) = mutate_once(&t, rng);
        t = n;
        names.push(what);
    }
    (t, names.join(" + "))
}

fn mutate_once(text: &str, rng: &mut Rng) -> (String, &'static str) {
    let nums = numbers(text);
    match rng.below(9) {
        0..=2 => {
            // Hostile numbers in place of real ones (several at once sometimes).
            let mut t = text.to_string();
            let mut picks: Vec<(usize, usize)> = (0..1 + rng.below(3))
                .filter_map(|_| rng.pick(&nums).copied())
                .collect();
            picks.sort_unstable();
            picks.dedup();
            for (s, e) in picks.into_iter().rev() {
                let h = HOSTILE_NUMBERS[rng.below(HOSTILE_NUMBERS.len())];
                t.replace_range(s..e, h);
            }
            (t, "hostile number")
        }
        3 => {
            let mut b = text.as_bytes().to_vec();
            for _ in 0..1 + rng.below(6) {
                if !b.is_empty() {
                    let i = rng.below(b.len());
                    b[i] = if rng.chance(50) {
                        b[i] ^ (1 << rng.below(8))
                    } else {
                        TEXT_BYTES[rng.below(TEXT_BYTES.len())]
                    };
                }
            }
            (String::from_utf8_lossy(&b).to_string(), "byte edits")
        }
        4 => {
            let cut = rng.below(text.len() + 1);
            let cut = (0..=cut)
                .rev()
                .find(|&c| text.is_char_boundary(c))
                .unwrap_or(0);
            (text[..cut].to_string(), "truncation")
        }
        5 => {
            let mut lines: Vec<&str> = text.lines().collect();
            if !lines.is_empty() {
                let i = rng.below(lines.len());
                match rng.below(3) {
                    0 => {
                        lines.remove(i);
                    }
                    1 => {
                        let l = lines[i];
                        for _ in 0..1 + rng.below(3) {
                            lines.insert(i, l);
                        }
                    }
                    _ => {
                        let j = rng.below(lines.len());
                        lines.swap(i, j);
                    }
                }
            }
            (lines.join("\n"), "lines deleted, duplicated or swapped")
        }
        6 => {
            let at = rng.below(text.len() + 1);
            let at = (0..=at)
                .rev()
                .find(|&c| text.is_char_boundary(c))
                .unwrap_or(0);
            let piece = match rng.below(4) {
                0 => "[".repeat(5000),
                1 => "{\"a\":".repeat(3000),
                2 => "x".repeat(100_000),
                _ => ",".repeat(1000),
            };
            let mut t = text.to_string();
            t.insert_str(at, &piece);
            (t, "structure bomb")
        }
        7 => {
            // A number made long (many digits) or a column/field duplicated.
            if let Some(&(s, e)) = rng.pick(&nums) {
                let mut t = text.to_string();
                t.replace_range(s..e, &"9".repeat(400));
                (t, "long number")
            } else {
                (text.to_string(), "long number (none)")
            }
        }
        _ => {
            let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
            if let Some(first) = lines.first_mut() {
                let cols: Vec<&str> = first.split(',').collect();
                if let Some(c) = rng.pick(&cols) {
                    *first = format!("{first},{c}");
                }
            }
            (lines.join("\n"), "header column duplicated")
        }
    }
}

/// One to three mutations of a safetensors model file.
pub fn mutate_model(bytes: &[u8], rng: &mut Rng) -> (Vec<u8>, String) {
    let mut b = bytes.to_vec();
    let mut names = Vec::new();
    for _ in 0..1 + rng.below(3) {
        names.push(mutate_model_once(&mut b, rng));
    }
    (b, names.join(" + "))
}

fn split(b: &[u8]) -> Option<(String, Vec<u8>)> {
    if b.len() < 8 {
        return None;
    }
    let mut l = [0u8; 8];
    l.copy_from_slice(&b[..8]);
    let n = u64::from_le_bytes(l) as usize;
    if n > b.len() - 8 {
        return None;
    }
    let header = String::from_utf8(b[8..8 + n].to_vec()).ok()?;
    Some((header, b[8 + n..].to_vec()))
}

fn join(header: &str, data: &[u8]) -> Vec<u8> {
    let mut out = (header.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

fn mutate_model_once(b: &mut Vec<u8>, rng: &mut Rng) -> &'static str {
    match rng.below(6) {
        0 => {
            if b.len() >= 8 {
                let v: u64 = [u64::MAX, 1 << 40, 0, 7, b.len() as u64][rng.below(5)];
                b[..8].copy_from_slice(&v.to_le_bytes());
            }
            "header length"
        }
        1 | 2 => {
            // The JSON header: hostile numbers in shapes, offsets and the metadata (bounds).
            if let Some((h, data)) = split(b) {
                let (h2, _) = mutate_text(&h, rng);
                *b = join(&h2, &data);
            }
            "header JSON"
        }
        3 => {
            // Bounds that overflow f32 or are degenerate.
            if let Some((h, data)) = split(b) {
                let key = ["input_min", "input_max"][rng.below(2)];
                let bad = ["1e-40", "1e308", "-1e308", "1e39", "5e-324", "0"][rng.below(6)];
                let h2 = replace_first_array_value(&h, key, bad);
                *b = join(&h2, &data);
            }
            "hostile bounds"
        }
        4 => {
            // Tensor data: NaN/inf/huge floats.
            if let Some((h, mut data)) = split(b) {
                for _ in 0..1 + rng.below(4) {
                    if data.len() >= 4 {
                        let i = 4 * rng.below(data.len() / 4);
                        let v: f32 = [f32::NAN, f32::INFINITY, f32::MAX, 1e-45][rng.below(4)];
                        data[i..i + 4].copy_from_slice(&v.to_le_bytes());
                    }
                }
                *b = join(&h, &data);
            }
            "tensor data"
        }
        _ => {
            let cut = rng.below(b.len() + 1);
            b.truncate(cut);
            "truncation"
        }
    }
}

/// In a safetensors header, `"key":"[a,b,...]"` (a JSON array as a string): the first value
/// replaced.
fn replace_first_array_value(header: &str, key: &str, value: &str) -> String {
    let pat = format!("\"{key}\":\"[");
    match header.find(&pat) {
        Some(k) => {
            let s = k + pat.len();
            let e = header[s..].find([',', ']']).map_or(header.len(), |e| s + e);
            format!("{}{value}{}", &header[..s], &header[e..])
        }
        None => header.to_string(),
    }
}

/// Bytes that matter to the parsers.
const TEXT_BYTES: &[u8] = b",:;-[]{}\"'#\n \t0.e$()&*!|>";
