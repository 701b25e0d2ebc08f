# corpus: a bare scalar at the top level
just some words
