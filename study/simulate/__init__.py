"""Simulated participants, apart from the server: answer policies (``policies``), the model
observer that answers from the stimulus audit (``observer``, no HTTP) and the scripted participant
that drives a running HIT server over HTTP (``http_participant``, needs ``requests``)."""
