# GPIO sources (filled in by the GPIO work).
