"""The plant: retarded systems (:mod:`.system`) and their initial histories (:mod:`.history`)."""
