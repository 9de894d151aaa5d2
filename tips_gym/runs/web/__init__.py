"""The teaching window as a web page: its server (:mod:`.server`) and its window (:mod:`.page`)."""
