//! Token estimates of prompt forms, so prompt sizes can be compared
//! offline.
//!
//! [`approx_tokens`] is always available (and what a WebAssembly guest
//! gets); exact counts with the o200k_base and cl100k_base encodings need
//! the `tokenizer` feature.

use serde::{Deserialize, Serialize};

use crate::graph::SkillGraph;
use crate::topology::Topology;

/// A rough token count: one token per word piece of up to five
/// characters, none for a `-` or `_` joining two word pieces (BPE merges
/// it with the next piece), one per other punctuation mark. Calibrated on
/// this crate's prompt forms against o200k_base and cl100k_base.
#[must_use]
pub fn approx_tokens(text: &str) -> usize {
    let mut n = 0usize;
    let mut run = 0usize;
    let mut pending_joiner = false;
    for ch in text.chars() {
        if ch.is_alphanumeric() {
            run += 1;
            pending_joiner = false;
        } else {
            if run > 0 {
                n += run.div_ceil(5);
            }
            if pending_joiner {
                n += 1;
            }
            pending_joiner = false;
            if (ch == '-' || ch == '_') && run > 0 {
                pending_joiner = true;
            } else if !ch.is_whitespace() {
                n += 1;
            }
            run = 0;
        }
    }
    n + run.div_ceil(5) + usize::from(pending_joiner)
}

/// A BPE encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Encoding {
    /// GPT-4o family.
    O200kBase,
    /// GPT-4 / GPT-3.5 family.
    Cl100kBase,
}

/// Token counts of every prompt form for one topology.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct PromptSizes {
    /// The compact topology text.
    pub topology: usize,
    /// The full SSG text (P and Δ).
    pub full: usize,
    /// The flat skill list.
    pub flat: usize,
    /// The JSON document.
    pub json: usize,
}

/// Counts tokens with a real encoding.
///
/// # Errors
/// [`crate::Error::Tokenizer`] if the encoding cannot be loaded.
#[cfg(feature = "tokenizer")]
pub fn count_tokens(text: &str, encoding: Encoding) -> crate::error::Result<usize> {
    use std::sync::OnceLock;
    static O200K: OnceLock<Option<tiktoken_rs::CoreBPE>> = OnceLock::new();
    static CL100K: OnceLock<Option<tiktoken_rs::CoreBPE>> = OnceLock::new();
    let bpe = match encoding {
        Encoding::O200kBase => O200K.get_or_init(|| tiktoken_rs::o200k_base().ok()),
        Encoding::Cl100kBase => CL100K.get_or_init(|| tiktoken_rs::cl100k_base().ok()),
    };
    bpe.as_ref()
        .map(|b| b.encode_ordinary(text).len())
        .ok_or_else(|| crate::error::Error::Tokenizer(format!("cannot load {encoding:?}")))
}

impl SkillGraph {
    /// Approximate token counts of every prompt form.
    #[must_use]
    pub fn approx_prompt_sizes(&self, topology: &Topology) -> PromptSizes {
        PromptSizes {
            topology: approx_tokens(&self.render_topology(topology)),
            full: approx_tokens(&self.render_full()),
            flat: approx_tokens(&self.render_flat()),
            json: approx_tokens(&self.to_json().unwrap_or_default()),
        }
    }

    /// Exact token counts of every prompt form.
    ///
    /// # Errors
    /// [`crate::Error::Tokenizer`] if the encoding cannot be loaded.
    #[cfg(feature = "tokenizer")]
    pub fn prompt_sizes(
        &self,
        topology: &Topology,
        encoding: Encoding,
    ) -> crate::error::Result<PromptSizes> {
        Ok(PromptSizes {
            topology: count_tokens(&self.render_topology(topology), encoding)?,
            full: count_tokens(&self.render_full(), encoding)?,
            flat: count_tokens(&self.render_flat(), encoding)?,
            json: count_tokens(&self.to_json()?, encoding)?,
        })
    }
}
