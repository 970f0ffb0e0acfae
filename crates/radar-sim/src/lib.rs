//! realistic synthetic Navtech radar traversals in the Oxford layout
