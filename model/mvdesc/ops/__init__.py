"""Operations on point clouds: pure functions of arrays (no file I/O, no model)."""
