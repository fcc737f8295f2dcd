"""The Gymnasium environments: registration of the ids (:mod:`.registration`), the single
environment (:mod:`.env`), the batched vector environment (:mod:`.vector_env`) and drawing
(:mod:`.render`)."""
