//! The sampler's starting sequence (method.md §5.3, editing; an addition to the paper): every face
//! slot of the 9N positions either holds a kept face, whose tokens are fixed for the whole run, or
//! is new and starts as [MASK]. Plain generation is the canvas with no kept face.
//!
//! Slots are whole faces, so a half-kept face cannot be expressed. New slots sit where faces with
//! their sort keys would sort among the kept faces (the tokenizer's order: a face's 9 tokens
//! compared lexicographically), so each new face keeps the positional prior the network learnt for
//! faces of its height.

use tssr_mesh::tokenizer::{FaceCount, TOKENS_PER_FACE};

use crate::error::{ModelError, Result};

/// A face's 9 tokens: z, y, x of its three vertices, in the tokenizer's order.
pub type FaceTokens = [u32; TOKENS_PER_FACE];

/// One face slot of a [`Canvas`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// A kept face: fixed tokens, never re-masked, never changed by the refiner.
    Kept(FaceTokens),
    /// A new face, sampled.
    New,
}

/// The face slots the sampler starts from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Canvas {
    slots: Vec<Slot>,
}

impl Canvas {
    /// N new faces and nothing kept: plain generation.
    pub fn blank(faces: FaceCount) -> Canvas {
        Canvas { slots: vec![Slot::New; faces.get()] }
    }

    /// The kept faces in sorted order with one new slot per entry of `new_keys`, each placed after
    /// every kept face whose tokens sort at or before its key. At least one new slot is needed.
    pub fn place(mut kept: Vec<FaceTokens>, mut new_keys: Vec<FaceTokens>) -> Result<Canvas> {
        if new_keys.is_empty() {
            return Err(ModelError::Input("an edit needs at least one new face".into()));
        }
        kept.sort_unstable();
        new_keys.sort_unstable();
        let mut slots = Vec::with_capacity(kept.len() + new_keys.len());
        let mut kept = kept.into_iter().peekable();
        for key in &new_keys {
            while let Some(f) = kept.next_if(|f| f <= key) {
                slots.push(Slot::Kept(f));
            }
            slots.push(Slot::New);
        }
        slots.extend(kept.map(Slot::Kept));
        Ok(Canvas { slots })
    }

    /// The slots in sequence order.
    pub fn slots(&self) -> &[Slot] {
        &self.slots
    }

    /// N: all faces, kept and new.
    pub fn faces(&self) -> FaceCount {
        FaceCount::new(self.slots.len()).expect("a canvas has at least one new slot")
    }

    /// How many slots are new.
    pub fn new_faces(&self) -> usize {
        self.slots.iter().filter(|s| **s == Slot::New).count()
    }

    /// How many slots are kept.
    pub fn kept_faces(&self) -> usize {
        self.slots.len() - self.new_faces()
    }

    /// Whether face slot `f` is kept.
    pub fn is_kept(&self, f: usize) -> bool {
        matches!(self.slots[f], Slot::Kept(_))
    }

    /// Per token position: whether it is fixed (belongs to a kept face).
    pub fn fixed_tokens(&self) -> Vec<bool> {
        self.slots.iter().flat_map(|s| [matches!(s, Slot::Kept(_)); TOKENS_PER_FACE]).collect()
    }

    /// The starting sequence: kept faces' tokens, `mask` in every new slot.
    pub fn start(&self, mask: u32) -> Vec<u32> {
        self.slots
            .iter()
            .flat_map(|s| match s {
                Slot::Kept(t) => *t,
                Slot::New => [mask; TOKENS_PER_FACE],
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn new_slots_sort_among_kept_faces_by_their_keys() {
        let f = |z: u32| [z, 0, 0, z, 1, 0, z, 0, 1];
        let c = Canvas::place(vec![f(9), f(1), f(5)], vec![f(5), f(0), f(7)]).unwrap();
        assert_eq!(c.slots(), [Slot::New, Slot::Kept(f(1)), Slot::Kept(f(5)), Slot::New, Slot::New, Slot::Kept(f(9))]);
        assert_eq!((c.faces().get(), c.new_faces(), c.kept_faces()), (6, 3, 3));
        let start = c.start(99);
        assert_eq!(&start[..9], &[99; 9]);
        assert_eq!(&start[9..18], &f(1));
        assert_eq!(c.fixed_tokens().iter().filter(|&&b| b).count(), 27);
        assert!(Canvas::place(vec![f(1)], vec![]).unwrap_err().to_string().contains("at least one new face"));
        assert_eq!(Canvas::blank(FaceCount::new(4).unwrap()).start(7), vec![7; 36]);
    }

    proptest! {
        /// Every kept face appears once, in sorted order, and every new slot's key sorts between its
        /// kept neighbours.
        #[test]
        fn placement_keeps_the_sort_order(
            kept in proptest::collection::vec(proptest::array::uniform9(0u32..8), 0..20),
            keys in proptest::collection::vec(proptest::array::uniform9(0u32..8), 1..20),
        ) {
            let c = Canvas::place(kept.clone(), keys.clone()).unwrap();
            let placed: Vec<FaceTokens> = c.slots().iter().filter_map(|s| match s { Slot::Kept(t) => Some(*t), Slot::New => None }).collect();
            let mut sorted = kept.clone();
            sorted.sort_unstable();
            prop_assert_eq!(placed, sorted);
            prop_assert_eq!(c.new_faces(), keys.len());
            let mut keys = keys;
            keys.sort_unstable();
            let mut next_key = keys.iter();
            let mut last_kept: Option<FaceTokens> = None;
            for (i, s) in c.slots().iter().enumerate() {
                match s {
                    Slot::Kept(t) => last_kept = Some(*t),
                    Slot::New => {
                        let key = next_key.next().unwrap();
                        prop_assert!(last_kept.is_none_or(|k| k <= *key));
                        let later = c.slots()[i..].iter().find_map(|s| match s { Slot::Kept(t) => Some(*t), Slot::New => None });
                        prop_assert!(later.is_none_or(|k| k > *key));
                    }
                }
            }
        }
    }
}
