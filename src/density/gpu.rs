//! GPU stage (in progress).
