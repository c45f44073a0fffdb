"""Built-in stages of meshseg, one module each."""
