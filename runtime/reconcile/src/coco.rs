//! COCO output: compressed RLE masks as pycocotools and faster-coco-eval write them, and the streaming
//! writer of a dataset directory (`images/<session>/<sequence>.png`, `annotations.json`,
//! `detections.json`).
//!
//! Streaming: images, annotations and detections go to line files under `OUT/.partial/` as each keyframe is
//! done; [`DatasetWriter::finish`] copies them into the two JSON files (written as `*.tmp`, then renamed) and
//! removes the line files. Memory holds one keyframe's lines at a time.

use std::fs::{self, File};
use std::io::{BufRead as _, BufReader, BufWriter, Write as _};
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::error::ReconcileError;

/// Column-major run lengths of the pixels for which `inside(x, y)` holds in a `width` x `height` image,
/// alternating outside/inside, starting with outside (COCO's uncompressed RLE). Only columns
/// `x_min..=x_max` are visited; the rest are outside.
pub fn column_major_runs(
    width: u32,
    height: u32,
    x_min: u32,
    x_max: u32,
    inside: impl Fn(u32, u32) -> bool,
    runs: &mut Vec<u32>,
) {
    runs.clear();
    let total = u64::from(width) * u64::from(height);
    let mut state = false;
    let mut run = u64::from(x_min) * u64::from(height);
    let mut visited = run;
    for x in x_min..=x_max.min(width.saturating_sub(1)) {
        for y in 0..height {
            let v = inside(x, y);
            if v != state {
                runs.push(run as u32);
                run = 0;
                state = v;
            }
            run += 1;
        }
        visited += u64::from(height);
    }
    if state {
        runs.push(run as u32);
        run = 0;
    }
    run += total - visited;
    if run > 0 || runs.is_empty() {
        runs.push(run as u32);
    }
}

/// The COCO compressed RLE string of `counts` (pycocotools' `rleToString`: each count, minus the count two
/// before it from the third on, in 5-bit groups, least significant first, 0x20 = more follows, + 48).
pub fn rle_string(counts: &[u32]) -> String {
    let mut s = String::with_capacity(counts.len() * 2);
    for (i, &c) in counts.iter().enumerate() {
        let mut x = i64::from(c);
        if i > 2 {
            x -= i64::from(counts[i - 2]);
        }
        loop {
            let mut c = (x & 0x1f) as u8;
            x >>= 5;
            let more = if c & 0x10 != 0 { x != -1 } else { x != 0 };
            if more {
                c |= 0x20;
            }
            s.push(char::from(c + 48));
            if !more {
                break;
            }
        }
    }
    s
}

/// A COCO `segmentation` object: `{"size": [h, w], "counts": "<string>"}`.
pub fn segmentation(width: u32, height: u32, runs: &[u32]) -> Value {
    json!({"size": [height, width], "counts": rle_string(runs)})
}

/// The classes of the map (`lookaround_map::class_names`) without the background, as COCO categories.
pub fn categories(class_names: &[String], background: usize) -> Value {
    Value::Array(
        class_names
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != background)
            .map(|(i, n)| json!({"id": i, "name": n, "supercategory": "object"}))
            .collect(),
    )
}

/// Partial line files, in the order [`DatasetWriter::finish`] assembles them.
const PARTIAL: [&str; 3] = ["images.jsonl", "annotations.jsonl", "detections.jsonl"];

/// Writes one dataset directory as keyframes come.
#[derive(Debug)]
pub struct DatasetWriter {
    out: PathBuf,
    lines: [BufWriter<File>; 3],
    /// Images written.
    pub images: u64,
    /// Annotations written.
    pub annotations: u64,
    /// Raw detections written.
    pub detections: u64,
}

impl DatasetWriter {
    /// Creates `out` (absent or empty) with `images/` and the partial line files.
    pub fn create(out: &Path) -> Result<Self, ReconcileError> {
        if fs::read_dir(out).is_ok_and(|mut d| d.next().is_some()) {
            return Err(ReconcileError::NotEmpty { out: out.into() });
        }
        let partial = out.join(".partial");
        fs::create_dir_all(&partial).map_err(ReconcileError::write(&partial))?;
        fs::create_dir_all(out.join("images")).map_err(ReconcileError::write(out.join("images")))?;
        let open = |name: &str| -> Result<BufWriter<File>, ReconcileError> {
            let path = partial.join(name);
            Ok(BufWriter::new(
                File::create(&path).map_err(ReconcileError::write(&path))?,
            ))
        };
        Ok(Self {
            out: out.to_path_buf(),
            lines: [open(PARTIAL[0])?, open(PARTIAL[1])?, open(PARTIAL[2])?],
            images: 0,
            annotations: 0,
            detections: 0,
        })
    }

    /// The dataset directory.
    pub fn out(&self) -> &Path {
        &self.out
    }

    fn line(&mut self, which: usize, value: &Value) -> Result<(), ReconcileError> {
        let path = self.out.join(".partial").join(PARTIAL[which]);
        let w = &mut self.lines[which];
        serde_json::to_writer(&mut *w, value)
            .map_err(std::io::Error::other)
            .and_then(|()| w.write_all(b"\n"))
            .map_err(ReconcileError::write(path))
    }

    /// The next image id (1-based).
    pub fn next_image_id(&self) -> u64 {
        self.images + 1
    }

    /// Adds an image entry (its `id` must be [`Self::next_image_id`]).
    pub fn image(&mut self, entry: &Value) -> Result<(), ReconcileError> {
        self.line(0, entry)?;
        self.images += 1;
        Ok(())
    }

    /// Adds an annotation; its `id` is set here (1-based).
    pub fn annotation(&mut self, mut entry: Value) -> Result<(), ReconcileError> {
        self.annotations += 1;
        entry["id"] = json!(self.annotations);
        self.line(1, &entry)
    }

    /// Adds a raw detection (COCO results format plus extras).
    pub fn detection(&mut self, entry: &Value) -> Result<(), ReconcileError> {
        self.detections += 1;
        self.line(2, entry)
    }

    /// Writes `annotations.json` (`head`'s keys, then `images` and `annotations`) and `detections.json` (a
    /// list), and removes the partial files.
    pub fn finish(mut self, head: &serde_json::Map<String, Value>) -> Result<(), ReconcileError> {
        for (w, name) in self.lines.iter_mut().zip(PARTIAL) {
            w.flush()
                .map_err(ReconcileError::write(self.out.join(".partial").join(name)))?;
        }
        let partial = self.out.join(".partial");
        let target = self.out.join("annotations.json");
        write_atomically(&target, |w| {
            w.write_all(b"{")?;
            for (k, v) in head {
                serde_json::to_writer(&mut *w, k)?;
                w.write_all(b": ")?;
                serde_json::to_writer(&mut *w, v)?;
                w.write_all(b",\n")?;
            }
            w.write_all(b"\"images\": ")?;
            copy_as_list(&partial.join(PARTIAL[0]), w)?;
            w.write_all(b",\n\"annotations\": ")?;
            copy_as_list(&partial.join(PARTIAL[1]), w)?;
            w.write_all(b"}\n")
        })?;
        write_atomically(&self.out.join("detections.json"), |w| {
            copy_as_list(&partial.join(PARTIAL[2]), w)?;
            w.write_all(b"\n")
        })?;
        fs::remove_dir_all(&partial).map_err(ReconcileError::write(&partial))
    }
}

/// `[line, line, ...]` of a file of JSON lines, streamed.
fn copy_as_list(path: &Path, w: &mut impl std::io::Write) -> std::io::Result<()> {
    let reader = BufReader::new(File::open(path)?);
    w.write_all(b"[")?;
    for (i, line) in reader.lines().enumerate() {
        if i > 0 {
            w.write_all(b",\n")?;
        }
        w.write_all(line?.as_bytes())?;
    }
    w.write_all(b"]")
}

fn write_atomically(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), ReconcileError> {
    let tmp = path.with_extension("json.tmp");
    let written = File::create(&tmp).and_then(|f| {
        let mut w = BufWriter::new(f);
        body(&mut w)?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()
    });
    written
        .and_then(|()| fs::rename(&tmp, path))
        .map_err(ReconcileError::write(path))
}

/// Writes an RGB8 image as PNG.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ReconcileError> {
    let file = File::create(path).map_err(ReconcileError::write(path))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let png = |source| ReconcileError::Png {
        path: path.into(),
        source,
    };
    let mut writer = encoder.write_header().map_err(png)?;
    writer.write_image_data(rgb).map_err(png)?;
    writer.finish().map_err(png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_are_column_major_and_cover_the_image() {
        // 4 wide, 3 high; set: (1, 0), (1, 1), (2, 2).
        let set = [(1, 0), (1, 1), (2, 2)];
        let mut runs = Vec::new();
        column_major_runs(4, 3, 1, 2, |x, y| set.contains(&(x, y)), &mut runs);
        // Column 0: 3 out; column 1: 2 in, 1 out; column 2: 2 out, 1 in; column 3: 3 out.
        assert_eq!(runs, vec![3, 2, 3, 1, 3]);
        assert_eq!(runs.iter().sum::<u32>(), 12);
        column_major_runs(4, 3, 0, 3, |_, _| false, &mut runs);
        assert_eq!(runs, vec![12]);
        column_major_runs(2, 2, 0, 1, |_, _| true, &mut runs);
        assert_eq!(runs, vec![0, 4]);
        // Inside up to the bottom of the last visited column, outside columns after it.
        column_major_runs(3, 2, 0, 0, |_, y| y == 1, &mut runs);
        assert_eq!(runs, vec![1, 1, 4]);
    }

    #[test]
    fn rle_strings_equal_pycocotools() {
        // Golden strings from faster_coco_eval (`mask.encode` of the masks; `frPyObjects` of the last runs, a
        // 640x480 image).
        assert_eq!(rle_string(&[3, 2, 3, 1, 3]), "323O0");
        assert_eq!(rle_string(&[0, 4]), "04");
        assert_eq!(rle_string(&[12]), "<");
        assert_eq!(rle_string(&[100_000, 37, 200, 5, 206_958]), "PeQ3U1X6POVmY6");
    }
}
