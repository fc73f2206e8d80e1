"""LTL layer: syntax trees, parser, semantics, Büchi translation and output formats."""
