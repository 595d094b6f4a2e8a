"""Reading datasets (rendered or imported) frame by frame, and the training-side data tools."""
