//! The Meshtron tokenizer (method.md §1), as a pipeline of named stages:
//! [`frame`] (up axis, normalise) → quantise ([`Vocab`]) → clean on the grid → sort → emit ([`encode`]),
//! and back ([`detokenize`]). [`TokenSeq`] is always a whole number of faces.
//!
//! The same pipeline also reproduces the authors' released tokenizer ([`Convention::Released`],
//! official-format.md §5); [`released`] adds its id layout and its detokeniser.

pub mod detokenize;
pub mod encode;
pub mod frame;
pub mod grammar;
pub mod released;
pub mod seq;
pub mod sequence_grammar;
pub mod text;
pub mod vocab;

pub use detokenize::{detokenize, DecodeOptions};
pub use encode::{tokenize, tokenize_in, tokenize_with, CleanReport, Convention, Tokenized, TokenizerOptions};
pub use frame::{Frame, Normalization, UpAxis};
pub use grammar::{collinear, FaceGrammar};
pub use released::{ReleasedTokenizer, ReleasedVocab, TriangleSoup};
pub use seq::{FaceCount, SharedVertexGroups, TokenPos, TokenSeq, TOKENS_PER_FACE};
pub use sequence_grammar::SequenceGrammar;
pub use vocab::{Rounding, Vocab};
