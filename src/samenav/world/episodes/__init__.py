"""Episode samplers, one module per task: they pick paths and targets in one house and produce the JSON-ready
records of that task's real annotation format (text from ``samenav.world.language``, token ids from the
bert-base-uncased WordPiece tokenizer)."""
