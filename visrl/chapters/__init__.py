"""One module per notebook chapter: its parameters (declared once) and chapter-specific helpers."""
