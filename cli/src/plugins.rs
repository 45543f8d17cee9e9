//! `--plugin PATH` handling (being written).
