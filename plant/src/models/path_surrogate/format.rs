//! The surrogate's own binary format: a magic, then every field little-endian, the samples
//! raw, each grid's shapes checked on reading.

use std::io::{Read, Write};

use super::{Grid, PathSurrogate, Target, MIN_POINTS};

/// The first bytes of [`PathSurrogate::write`]'s format.
const MAGIC: &[u8; 8] = b"PATHSUR4";
/// The format before the muscles on their exact paths, which it lacks at its end; read as a
/// surrogate without any.
const MAGIC_3: &[u8; 8] = b"PATHSUR3";
/// The most items a length in that format may announce (a guard against a corrupt file).
const MAX_ITEMS: usize = 1 << 34;

/// Writes the little-endian fields of [`PathSurrogate::write`].
struct Writer<W: Write>(W);

impl<W: Write> Writer<W> {
    fn usize(&mut self, v: usize) -> std::io::Result<()> {
        self.0.write_all(&(v as u64).to_le_bytes())
    }
    fn usizes(&mut self, v: &[usize]) -> std::io::Result<()> {
        self.usize(v.len())?;
        v.iter().try_for_each(|&x| self.usize(x))
    }
    fn f64s(&mut self, v: &[f64]) -> std::io::Result<()> {
        self.usize(v.len())?;
        v.iter()
            .try_for_each(|x| self.0.write_all(&x.to_le_bytes()))
    }
    fn f32s(&mut self, v: &[f32]) -> std::io::Result<()> {
        self.usize(v.len())?;
        for chunk in v.chunks(8192) {
            let bytes: Vec<u8> = chunk.iter().flat_map(|x| x.to_le_bytes()).collect();
            self.0.write_all(&bytes)?;
        }
        Ok(())
    }
}

/// Reads what [`Writer`] wrote.
struct Reader<R: Read>(R);

fn read_error(e: std::io::Error) -> String {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        "the path surrogate ends early".into()
    } else {
        format!("reading the path surrogate: {e}")
    }
}

impl<R: Read> Reader<R> {
    fn usize(&mut self) -> Result<usize, String> {
        let mut bytes = [0u8; 8];
        self.0.read_exact(&mut bytes).map_err(read_error)?;
        usize::try_from(u64::from_le_bytes(bytes)).map_err(|e| e.to_string())
    }
    fn len(&mut self) -> Result<usize, String> {
        let n = self.usize()?;
        if n > MAX_ITEMS {
            return Err(format!("the path surrogate announces {n} items"));
        }
        Ok(n)
    }
    fn usizes(&mut self) -> Result<Vec<usize>, String> {
        let n = self.len()?;
        (0..n).map(|_| self.usize()).collect()
    }
    fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len()?;
        (0..n)
            .map(|_| {
                let mut bytes = [0u8; 8];
                self.0.read_exact(&mut bytes).map_err(read_error)?;
                Ok(f64::from_le_bytes(bytes))
            })
            .collect()
    }
    /// One grid, its fields in the order [`PathSurrogate::write`] writes them (unchecked).
    fn grid(&mut self) -> Result<Grid, String> {
        // A struct expression evaluates its fields in the order written: the file's order.
        Ok(Grid {
            coordinates: self.usizes()?,
            lo: self.f64s()?,
            step: self.f64s()?,
            points: self.usizes()?,
            strides: self.usizes()?,
            targets: self.targets()?,
            lengths: self.lengths()?,
            base: self.f64s()?,
            values: self.f32s()?,
        })
    }
    /// A grid's functions: each its kind (0 length, 1 moment arm), muscle and coordinate.
    fn targets(&mut self) -> Result<Vec<Target>, String> {
        let n = self.len()?;
        (0..n)
            .map(|_| {
                let (kind, muscle, coordinate) = (self.usize()?, self.usize()?, self.usize()?);
                match kind {
                    0 => Ok(Target::Length { muscle }),
                    1 => Ok(Target::MomentArm { muscle, coordinate }),
                    k => Err(format!("the path surrogate has a target of kind {k}")),
                }
            })
            .collect()
    }
    /// A grid's lengths: each its position among the targets and its moment-arm rows'.
    fn lengths(&mut self) -> Result<Vec<(usize, Vec<usize>)>, String> {
        let n = self.len()?;
        (0..n)
            .map(|_| Ok((self.usize()?, self.usizes()?)))
            .collect()
    }
    /// Read in chunks through a small buffer into the one allocation they end in.
    fn f32s(&mut self) -> Result<Vec<f32>, String> {
        let n = self.len()?;
        let mut out = Vec::with_capacity(n.min(1 << 24));
        let mut buffer = vec![0u8; 1 << 16];
        let mut left = n;
        while left > 0 {
            let take = left.min(buffer.len() / 4);
            let bytes = &mut buffer[..4 * take];
            self.0.read_exact(bytes).map_err(read_error)?;
            out.extend(
                bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))),
            );
            left -= take;
        }
        Ok(out)
    }
}

impl PathSurrogate {
    /// Writes the surrogate: a magic, then every field little-endian, the samples as raw f32,
    /// which [`PathSurrogate::read`] reads back bit for bit at about the speed of a copy
    /// (arm26's exported surrogate: 3.9 MB, about 2 ms, where bincode of the f64 samples took
    /// 7-9 ms).
    pub fn write(&self, writer: impl Write) -> std::io::Result<()> {
        let mut w = Writer(writer);
        w.0.write_all(MAGIC)?;
        w.usize(self.n_coordinates)?;
        w.usize(self.n_muscles)?;
        w.usize(self.samples)?;
        w.usize(self.spans.len())?;
        self.spans.iter().try_for_each(|s| w.usizes(s))?;
        w.usize(self.grids.len())?;
        for g in &self.grids {
            w.usizes(&g.coordinates)?;
            w.f64s(&g.lo)?;
            w.f64s(&g.step)?;
            w.usizes(&g.points)?;
            w.usizes(&g.strides)?;
            w.usize(g.targets.len())?;
            for t in &g.targets {
                let (kind, muscle, coordinate) = match *t {
                    Target::Length { muscle } => (0, muscle, 0),
                    Target::MomentArm { muscle, coordinate } => (1, muscle, coordinate),
                };
                w.usize(kind)?;
                w.usize(muscle)?;
                w.usize(coordinate)?;
            }
            w.usize(g.lengths.len())?;
            for (f, rows) in &g.lengths {
                w.usize(*f)?;
                w.usizes(rows)?;
            }
            w.f64s(&g.base)?;
            w.f32s(&g.values)?;
        }
        w.usizes(&self.exact)?;
        w.0.flush()
    }

    /// [`PathSurrogate::write`] into bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut bytes = Vec::new();
        self.write(&mut bytes).expect("writing to memory");
        bytes
    }

    /// The surrogate [`PathSurrogate::write`] wrote, its shapes checked (an error, not a
    /// panic, for a truncated, foreign or inconsistent file).
    pub fn read(reader: impl Read) -> Result<Self, String> {
        let mut r = Reader(reader);
        let mut magic = [0u8; 8];
        r.0.read_exact(&mut magic).map_err(read_error)?;
        if &magic != MAGIC && &magic != MAGIC_3 {
            return Err("not a path surrogate of this version (its magic differs)".into());
        }
        let n_coordinates = r.usize()?;
        let n_muscles = r.usize()?;
        let samples = r.usize()?;
        let n_spans = r.len()?;
        let spans = (0..n_spans)
            .map(|_| r.usizes())
            .collect::<Result<Vec<_>, _>>()?;
        let n_grids = r.len()?;
        let mut grids = Vec::new();
        for _ in 0..n_grids {
            let grid = r.grid()?;
            grid.check(n_coordinates, n_muscles)?;
            grids.push(grid);
        }
        let exact = if &magic == MAGIC {
            r.usizes()?
        } else {
            Vec::new()
        };
        let mut rest = [0u8; 1];
        if r.0.read(&mut rest).map_err(read_error)? != 0 {
            return Err("the path surrogate has bytes after its end".into());
        }
        if spans.len() != n_muscles || spans.iter().flatten().any(|&c| c >= n_coordinates) {
            return Err("the path surrogate's spans are not one per muscle".into());
        }
        let gridded = |m: usize| grids.iter().any(|g| g.holds(m));
        if exact.windows(2).any(|w| w[0] >= w[1])
            || exact.iter().any(|&m| m >= n_muscles || gridded(m))
        {
            return Err(
                "the path surrogate's exact muscles are not distinct muscles off its grids".into(),
            );
        }
        if let Some(m) = (0..n_muscles).find(|&m| !gridded(m) && exact.binary_search(&m).is_err()) {
            return Err(format!(
                "the path surrogate has neither samples nor an exact path for muscle {m}"
            ));
        }
        Ok(Self {
            n_coordinates,
            n_muscles,
            spans,
            grids,
            exact,
            samples,
        })
    }

    /// [`PathSurrogate::read`] from bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        Self::read(bytes)
    }
}

impl Grid {
    /// Whether a function of the grid is muscle `m`'s.
    fn holds(&self, m: usize) -> bool {
        self.targets.iter().any(|t| match *t {
            Target::Length { muscle } | Target::MomentArm { muscle, .. } => muscle == m,
        })
    }

    /// That the shapes agree, so that `evaluate` cannot index out of bounds.
    fn check(&self, n_coordinates: usize, n_muscles: usize) -> Result<(), String> {
        let d = self.coordinates.len();
        let bad = |what: &str| Err(format!("the path surrogate's grid is inconsistent: {what}"));
        if d > 8
            || [
                self.lo.len(),
                self.step.len(),
                self.points.len(),
                self.strides.len(),
            ] != [d; 4]
        {
            return bad("its coordinates");
        }
        if self.coordinates.iter().any(|&c| c >= n_coordinates)
            || self.points.iter().any(|&p| p < MIN_POINTS)
        {
            return bad("a coordinate or its points");
        }
        let nodes = self
            .points
            .iter()
            .try_fold(1usize, |a, &b| a.checked_mul(b));
        let mut stride = 1;
        for (k, &s) in self.strides.iter().enumerate() {
            if s != stride {
                return bad("its strides");
            }
            stride *= self.points[k];
        }
        let nf = self.targets.len();
        if self.base.len() != nf {
            return bad("its bases");
        }
        if nodes.and_then(|n| n.checked_mul(nf)) != Some(self.values.len()) {
            return bad("its samples");
        }
        for t in &self.targets {
            match *t {
                Target::Length { muscle } if muscle < n_muscles => {}
                Target::MomentArm { muscle, coordinate }
                    if muscle < n_muscles && coordinate < n_coordinates => {}
                _ => return bad("a target"),
            }
        }
        for (f, rows) in &self.lengths {
            if !matches!(self.targets.get(*f), Some(Target::Length { .. }))
                || rows.len() != d
                || rows.iter().any(|&r| r >= nf)
            {
                return bad("a length's moment arms");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::musculoskeletal::Musculoskeletal;
    use crate::models::path_surrogate::SurrogateSettings;

    #[test]
    fn the_binary_format_reads_back_bit_for_bit_and_refuses_damage() {
        let body = Musculoskeletal::forearm();
        let coarse = SurrogateSettings {
            spacing: 0.3,
            max_samples: 300,
            ..SurrogateSettings::default()
        };
        let a = PathSurrogate::fit(&body, &coarse).unwrap();
        let bytes = a.to_bytes();
        let b = PathSurrogate::from_bytes(&bytes).unwrap();
        assert_eq!(a, b);
        let q = [0.4, 0.1, 0.2, -0.1];
        assert_eq!(a.geometry(&body, &q), b.geometry(&body, &q));
        for cut in [0, 7, 8, 100, bytes.len() - 1] {
            assert!(
                PathSurrogate::from_bytes(&bytes[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(PathSurrogate::from_bytes(&longer).is_err());
        let mut foreign = bytes.clone();
        foreign[0] ^= 1;
        assert!(PathSurrogate::from_bytes(&foreign).is_err());
        // A grid's point count that does not match its samples.
        let mut inconsistent = a.clone();
        inconsistent.grids[0].points[0] += 1;
        assert!(PathSurrogate::from_bytes(&inconsistent.to_bytes()).is_err());
        // The format before the exact muscles: the same bytes without the list at the end.
        assert!(a.exact.is_empty());
        let mut version_3 = bytes[..bytes.len() - 8].to_vec();
        version_3[..8].copy_from_slice(MAGIC_3);
        assert_eq!(PathSurrogate::from_bytes(&version_3).unwrap(), a);
    }

    #[test]
    fn the_exact_muscles_read_back_and_must_be_off_the_grids() {
        let body = Musculoskeletal::forearm();
        let settings = SurrogateSettings {
            spacing: 0.3,
            max_samples: 300,
            exact_beyond: Some(1.5),
            ..SurrogateSettings::default()
        };
        let a = PathSurrogate::fit(&body, &settings).unwrap();
        assert!(!a.exact.is_empty());
        let b = PathSurrogate::from_bytes(&a.to_bytes()).unwrap();
        assert_eq!(a, b);
        let gridded = (0..a.n_muscles).find(|&m| a.grids.iter().any(|g| g.holds(m)));
        // Out of range, repeated, also on a grid, and one exact muscle left out (no geometry).
        for forged in [
            vec![a.n_muscles],
            vec![a.exact[0], a.exact[0]],
            vec![gridded.unwrap()],
            a.exact[1..].to_vec(),
        ] {
            let mut c = a.clone();
            c.exact = forged.clone();
            assert!(
                PathSurrogate::from_bytes(&c.to_bytes()).is_err(),
                "{forged:?}"
            );
        }
    }
}
