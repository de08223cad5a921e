"""Worker-side object library tools: the docs pictures, look-alike likelihood ratios, targets."""
