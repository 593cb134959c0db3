"""Classical schemes the learned coders are judged against."""
