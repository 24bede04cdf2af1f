//! Integration tests of `momastage-ssg` over its public API.

mod golden;
mod kitchen;
mod props;
mod scenarios;
