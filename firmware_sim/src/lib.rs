//! Software-in-the-loop simulator of the skyhook team (filled in by its own issue).
