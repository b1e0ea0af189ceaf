"""File input and output: mesh readers, USD writer, atomic file writes."""
