pub mod builder;
pub mod library;
