"""The paper's studies, each a small declarative recipe."""
