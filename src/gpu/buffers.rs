//! Device buffers that grow on demand, and read-back.
