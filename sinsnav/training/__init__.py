"""Training the paper's network: training segments from processed flights (:mod:`.data`,
which runs the pipeline) and the torch fit (:mod:`.train`, the only module that imports
torch). A stage above the pipeline, so that the pipeline can apply a model (:mod:`sinsnav.nn`)
without the training code importing back into it.
"""
