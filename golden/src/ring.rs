//! A fixed-capacity FIFO ring: no allocation, capacity a compile-time power of two. The *logical* depth of a
//! hardware FIFO (a parameter of the core) is enforced by the caller; the ring only has to be at least as large.

#[derive(Clone, Debug)]
pub(crate) struct Ring<T: Copy + Default, const C: usize> {
    buf: [T; C],
    head: usize,
    len: usize,
}

impl<T: Copy + Default, const C: usize> Ring<T, C> {
    const MASK: usize = {
        assert!(C.is_power_of_two());
        C - 1
    };

    pub(crate) fn new() -> Self {
        Ring { buf: [T::default(); C], head: 0, len: 0 }
    }

    #[inline]
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// The head entry, if any.
    #[inline]
    pub(crate) fn front(&self) -> Option<&T> {
        (self.len != 0).then(|| &self.buf[self.head])
    }

    #[inline]
    pub(crate) fn push(&mut self, v: T) {
        assert!(self.len < C, "ring overflow (model invariant broken)");
        self.buf[(self.head + self.len) & Self::MASK] = v;
        self.len += 1;
    }

    #[inline]
    pub(crate) fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let v = self.buf[self.head];
        self.head = (self.head + 1) & Self::MASK;
        self.len -= 1;
        Some(v)
    }
}
