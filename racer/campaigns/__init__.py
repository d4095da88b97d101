"""The paper's simulation studies as campaigns of seeded flights, with intervals."""
