"""Work beyond one part and one process: a catalogue of parts planned independently
(:mod:`.catalogue`) on Dask workers when given some (:mod:`.distributed`)."""
