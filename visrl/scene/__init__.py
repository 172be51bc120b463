"""The rooms as geometry (walls, flight areas, markers, headings): below vision and the room model, which both read it."""
