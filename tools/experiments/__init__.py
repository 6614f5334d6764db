"""The experiments: many in-process episodes and their tables (the paper's Sec. V and beyond)."""
