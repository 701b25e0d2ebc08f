# corpus: only a comment: the document is null
# nothing
