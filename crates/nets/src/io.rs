//! Weights as safetensors files with PyTorch names and shapes (f32, little-endian).
//!
//! A file written here loads with `safetensors.torch.load_file` into the equivalent PyTorch
//! `nn.Sequential` via `load_state_dict` (checked by `tools/check_safetensors_torch.py`). The layer
//! spec is stored as JSON in the metadata under `"layers"`.

use crate::{NetError, Sequential};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;
use std::path::Path;

impl Sequential {
    /// The parameters as safetensors bytes.
    pub fn to_safetensors_bytes(&self) -> Result<Vec<u8>, NetError> {
        let bytes: Vec<Vec<u8>> = self
            .param_infos()
            .iter()
            .map(|i| self.params()[i.offset..i.offset + i.len].iter().flat_map(|v| v.to_le_bytes()).collect())
            .collect();
        let mut views = Vec::with_capacity(bytes.len());
        for (i, b) in self.param_infos().iter().zip(&bytes) {
            let v = TensorView::new(Dtype::F32, i.shape.clone(), b)
                .map_err(|e| NetError::Format { path: i.name.clone(), msg: e.to_string() })?;
            views.push((i.name.clone(), v));
        }
        let layers = serde_json::to_string(self.specs())
            .map_err(|e| NetError::Format { path: "layers".into(), msg: e.to_string() })?;
        let meta = HashMap::from([("layers".to_string(), layers)]);
        safetensors::serialize(views, Some(meta))
            .map_err(|e| NetError::Format { path: "<safetensors>".into(), msg: e.to_string() })
    }

    /// Writes the parameters to `path` atomically: a temporary file in the same folder
    /// (`.<name>.tmp<pid>`, the pattern a results folder cleans up after a kill), synced, then
    /// renamed; on any failure the temporary file is removed.
    pub fn save_safetensors(&self, path: &Path) -> Result<(), NetError> {
        use std::io::Write;
        let bytes = self.to_safetensors_bytes()?;
        let name =
            path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "weights".into());
        let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
        let res = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
            drop(f);
            std::fs::rename(&tmp, path)
        })();
        if res.is_err() {
            std::fs::remove_file(&tmp).ok();
        }
        res.map_err(|source| NetError::Io { path: path.to_path_buf(), source })
    }

    /// Loads parameters from safetensors bytes; `origin` names the source in errors. The tensor names
    /// must be exactly the network's and every shape must match (f32 only) and every value must be finite (NaN or ±inf weights are refused);
    /// nothing changes on error.
    pub fn load_safetensors_bytes(&mut self, bytes: &[u8], origin: &str) -> Result<(), NetError> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| NetError::Format { path: origin.to_string(), msg: e.to_string() })?;
        let tensors = st.tensors();
        // Every error names the source: a wrong, missing or extra tensor too.
        self.check_named(tensors.iter().map(|(n, v)| (n.as_str(), v.shape())))
            .map_err(|e| NetError::Format { path: origin.to_string(), msg: e.to_string() })?;
        for (name, v) in &tensors {
            if v.dtype() != Dtype::F32 {
                return Err(NetError::Format {
                    path: origin.to_string(),
                    msg: format!("tensor '{name}' has dtype {:?}, expected F32", v.dtype()),
                });
            }
        }
        for (name, v) in &tensors {
            if let Some(k) = v
                .data()
                .chunks_exact(4)
                .position(|c| !f32::from_le_bytes([c[0], c[1], c[2], c[3]]).is_finite())
            {
                return Err(NetError::Format {
                    path: origin.to_string(),
                    msg: format!("tensor '{name}' has a non-finite value at flat index {k}"),
                });
            }
        }
        for (name, v) in &tensors {
            let info = self.param_infos().iter().find(|i| &i.name == name).cloned();
            if let Some(info) = info {
                let dst = &mut self.params_mut()[info.offset..info.offset + info.len];
                for (d, c) in dst.iter_mut().zip(v.data().chunks_exact(4)) {
                    *d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                }
            }
        }
        Ok(())
    }

    /// Loads parameters from a safetensors file (see [`Sequential::load_safetensors_bytes`]).
    pub fn load_safetensors(&mut self, path: &Path) -> Result<(), NetError> {
        let bytes =
            std::fs::read(path).map_err(|source| NetError::Io { path: path.to_path_buf(), source })?;
        self.load_safetensors_bytes(&bytes, &path.display().to_string())
    }

    /// Builds the network a safetensors file written by [`Sequential::save_safetensors`]
    /// describes (its layer spec under the metadata key `"layers"`) and loads its parameters into
    /// it. Dropout layers draw from a stream of seed 0 (they act only in training mode).
    pub fn from_safetensors(path: &Path) -> Result<Sequential, NetError> {
        let bytes =
            std::fs::read(path).map_err(|source| NetError::Io { path: path.to_path_buf(), source })?;
        let origin = path.display().to_string();
        let format = |msg: String| NetError::Format { path: origin.clone(), msg };
        let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(|e| format(e.to_string()))?;
        let layers = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get("layers"))
            .ok_or_else(|| format("no layer spec (metadata key \"layers\")".into()))?;
        let specs: Vec<crate::LayerSpec> =
            serde_json::from_str(layers).map_err(|e| format(format!("metadata \"layers\": {e}")))?;
        let mut net = Sequential::new(&specs, 0)?;
        net.load_safetensors_bytes(&bytes, &origin)?;
        Ok(net)
    }
}
