//! The tensors of `model.safetensors`, by their Hugging Face names, as the packed pass
//! ([`super::fast`]) asks for them.
//!
//! Why not burn's store: it fills a burn module, transposing every linear weight on the way,
//! which the packed pass then copied out and packed again: three fresh copies of the model.
//! Read here, each tensor goes from the file into the packed layout through one buffer. The
//! unit tests of [`super::fast`] load a burn module through burn's store from the same
//! tensors and hold the pass to it.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use safetensors::Dtype;
use safetensors::tensor::Metadata;

/// Named tensors, row-major, as `f32`.
pub(crate) trait Tensors {
    /// Appends the tensor `name` (PyTorch's layout: a linear weight is `[out][in]`) to `out`.
    /// The error names the tensor, and says whether it is missing or of another shape than
    /// `shape`.
    fn read_into(&self, name: &str, shape: &[usize], out: &mut Vec<f32>) -> Result<(), String>;

    fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, String> {
        let mut out = Vec::new();
        self.read_into(name, shape, &mut out)?;
        Ok(out)
    }
}

/// A `model.safetensors` file, read a tensor at a time.
///
/// Not read whole into memory first: a fresh buffer costs a page fault per 4 KB page on its
/// first write, and a buffer of the whole file would be faulted in next to the model itself.
/// Each tensor is read straight into its `f32`s instead.
pub(crate) struct SafetensorsFile {
    file: File,
    metadata: Metadata,
    /// Where the first tensor's data starts: after the header's length and the header.
    data_start: u64,
}

impl SafetensorsFile {
    /// Reads the header; the error says what is wrong with the file.
    pub fn open(path: &Path) -> Result<Self, String> {
        let mut file = File::open(path).map_err(|e| e.to_string())?;
        let file_len = file.metadata().map_err(|e| e.to_string())?.len();
        let mut header_len = [0; 8];
        file.read_exact(&mut header_len)
            .map_err(|_| "the file is shorter than a header".to_owned())?;
        let header_len = u64::from_le_bytes(header_len);
        if header_len > file_len - 8 {
            return Err(format!(
                "the header is {header_len} bytes, more than the file holds ({file_len})"
            ));
        }
        let mut header = vec![0; header_len as usize];
        file.read_exact(&mut header).map_err(|e| e.to_string())?;
        let metadata: Metadata =
            serde_json::from_slice(&header).map_err(|e| format!("its header: {e}"))?;
        let data_start = 8 + header_len;
        // The header checks that the tensors follow one another; so the last one's end is the
        // data's length, and a cut file is refused here rather than at some tensor.
        let data_len = metadata
            .tensors()
            .values()
            .map(|t| t.data_offsets.1 as u64)
            .max()
            .unwrap_or(0);
        if data_start + data_len != file_len {
            return Err(format!(
                "the header lists {data_len} bytes of tensors, the file holds {}",
                file_len - data_start
            ));
        }
        Ok(Self {
            file,
            metadata,
            data_start,
        })
    }
}

impl Tensors for SafetensorsFile {
    fn read_into(&self, name: &str, shape: &[usize], out: &mut Vec<f32>) -> Result<(), String> {
        // BERT checkpoints saved from a task model carry the backbone under `bert.`.
        let info = self
            .metadata
            .info(name)
            .or_else(|| self.metadata.info(&format!("bert.{name}")))
            .ok_or_else(|| format!("tensor {name} is missing"))?;
        if info.shape != shape {
            return Err(format!(
                "tensor {name} has shape {:?}, config.json makes it {shape:?}",
                info.shape
            ));
        }
        let read_error = |e: std::io::Error| format!("tensor {name}: {e}");
        let mut file = &self.file;
        file.seek(SeekFrom::Start(
            self.data_start + info.data_offsets.0 as u64,
        ))
        .map_err(read_error)?;
        let n: usize = shape.iter().product();
        let start = out.len();
        match info.dtype {
            Dtype::F32 => {
                out.resize(start + n, 0.0);
                let values = &mut out[start..];
                file.read_exact(bytemuck::cast_slice_mut(values))
                    .map_err(read_error)?;
                if cfg!(target_endian = "big") {
                    for v in values {
                        *v = f32::from_bits(u32::from_le(v.to_bits()));
                    }
                }
            }
            dtype @ (Dtype::F16 | Dtype::BF16) => {
                let mut bytes = vec![0; 2 * n];
                file.read_exact(&mut bytes).map_err(read_error)?;
                let halves = bytes.chunks_exact(2).map(|b| [b[0], b[1]]);
                if dtype == Dtype::F16 {
                    out.extend(halves.map(|b| half::f16::from_le_bytes(b).to_f32()));
                } else {
                    out.extend(halves.map(|b| half::bf16::from_le_bytes(b).to_f32()));
                }
            }
            other => return Err(format!("tensor {name} is {other:?}, not a float type")),
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use std::cell::RefCell;

    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use safetensors::tensor::TensorView;

    use super::*;

    /// A tensor's name, shape and values.
    type Drawn = (String, Vec<usize>, Vec<f32>);

    /// Uniform values in `[−1, 1)` under whatever names are asked for, kept so that a burn
    /// module can be loaded from the very same tensors ([`Self::to_safetensors`]).
    pub(crate) struct RandomTensors {
        rng: RefCell<StdRng>,
        drawn: RefCell<Vec<Drawn>>,
    }

    impl RandomTensors {
        pub fn new(seed: u64) -> Self {
            Self {
                rng: RefCell::new(StdRng::seed_from_u64(seed)),
                drawn: RefCell::default(),
            }
        }

        /// Every tensor drawn so far, as a `model.safetensors` file.
        pub fn to_safetensors(&self) -> Vec<u8> {
            let drawn = self.drawn.borrow();
            let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = drawn
                .iter()
                .map(|(name, shape, values)| {
                    let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
                    (name.clone(), shape.clone(), bytes)
                })
                .collect();
            let views = bytes.iter().map(|(name, shape, data)| {
                let view = TensorView::new(Dtype::F32, shape.clone(), data).unwrap();
                (name.as_str(), view)
            });
            safetensors::serialize(views, None).unwrap()
        }
    }

    impl Tensors for RandomTensors {
        fn read_into(&self, name: &str, shape: &[usize], out: &mut Vec<f32>) -> Result<(), String> {
            let mut rng = self.rng.borrow_mut();
            let n = shape.iter().product();
            let values: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
            out.extend_from_slice(&values);
            let mut drawn = self.drawn.borrow_mut();
            assert!(drawn.iter().all(|(n, ..)| n != name), "{name} asked twice");
            drawn.push((name.to_owned(), shape.to_vec(), values));
            Ok(())
        }
    }

    /// `tensors` written out as a file, opened.
    fn open(
        dir: &tempfile::TempDir,
        tensors: &[(&str, Dtype, Vec<usize>, Vec<u8>)],
    ) -> SafetensorsFile {
        let views = tensors.iter().map(|(name, dtype, shape, data)| {
            (*name, TensorView::new(*dtype, shape.clone(), data).unwrap())
        });
        let path = dir.path().join("model.safetensors");
        std::fs::write(&path, safetensors::serialize(views, None).unwrap()).unwrap();
        SafetensorsFile::open(&path).unwrap()
    }

    #[test]
    fn every_float_type_reads_as_f32_and_the_bert_prefix_is_optional() {
        let f32s: Vec<u8> = [1.5f32, -2.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let f16s: Vec<u8> = [1.5f32, -2.0]
            .iter()
            .flat_map(|v| half::f16::from_f32(*v).to_le_bytes())
            .collect();
        let bf16s: Vec<u8> = [1.5f32, -2.0]
            .iter()
            .flat_map(|v| half::bf16::from_f32(*v).to_le_bytes())
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let tensors = open(
            &dir,
            &[
                ("a", Dtype::F32, vec![2], f32s),
                ("bert.b", Dtype::F16, vec![1, 2], f16s),
                ("c", Dtype::BF16, vec![2], bf16s),
            ],
        );
        assert_eq!(tensors.get("a", &[2]).unwrap(), [1.5, -2.0]);
        assert_eq!(tensors.get("b", &[1, 2]).unwrap(), [1.5, -2.0]);
        // Appended: a layer's query, key and value go into one buffer.
        let mut out = vec![7.0];
        tensors.read_into("c", &[2], &mut out).unwrap();
        assert_eq!(out, [7.0, 1.5, -2.0]);
    }

    #[test]
    fn a_missing_tensor_a_wrong_shape_and_a_wrong_type_name_the_tensor() {
        let dir = tempfile::tempdir().unwrap();
        let tensors = open(
            &dir,
            &[
                ("w", Dtype::F32, vec![2, 1], vec![0; 8]),
                ("ids", Dtype::I64, vec![1], vec![0; 8]),
            ],
        );
        assert_eq!(tensors.get("v", &[2]).unwrap_err(), "tensor v is missing");
        assert_eq!(
            tensors.get("w", &[1, 2]).unwrap_err(),
            "tensor w has shape [2, 1], config.json makes it [1, 2]"
        );
        assert_eq!(
            tensors.get("ids", &[1]).unwrap_err(),
            "tensor ids is I64, not a float type"
        );
    }

    #[test]
    fn a_cut_file_is_refused_when_it_is_opened() {
        let dir = tempfile::tempdir().unwrap();
        open(&dir, &[("w", Dtype::F32, vec![4], vec![0; 16])]);
        let path = dir.path().join("model.safetensors");
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.truncate(bytes.len() - 4);
        std::fs::write(&path, bytes).unwrap();
        let err = SafetensorsFile::open(&path).err().unwrap();
        assert_eq!(
            err,
            "the header lists 16 bytes of tensors, the file holds 12"
        );
    }
}
