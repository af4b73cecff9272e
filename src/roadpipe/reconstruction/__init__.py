"""The reconstruction floor: the record every input becomes, the readers that make it,
the methods (one Reconstructor each, one registry), the model store and the pipeline
record -> method -> reconstruction -> assessment that every application calls.
"""
