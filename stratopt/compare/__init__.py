"""Side-by-side comparisons: stratopt's variants and third-party peers on the same goals."""
